"""Stage ``bench_gp``: the exact GP by dense Cholesky and by conjugate gradients, side by side.

Both train on the exact variant's own training rows (``gp.exact``, its
``max_points`` subset included; at most ``bench_gp.max_points`` of them, the same
stratified thinning), each in a fresh process so that its peak
memory is its own, from the same initialisation and seed; the only difference is
``max_cholesky_size`` (all rows vs 0).  Recorded per path: the estimate printed
before training (:mod:`pipeline.gp.sizing`), the measured training time and peak
memory, the hyperparameters, and the ARX+GP hold-out RMSE on the test runs
(eq. 9b, the protocol of ``train_gp``).

Beside them, the exact objective against its LAPACK floor (``bench_gp.evaluation``): for each size ``n``, a
deterministic subset of ``n`` discrepancy rows, one evaluation of the log marginal likelihood and its gradient
(:class:`pipeline.gp.marginal.ExactObjective`, and the same through gpytorch's automatic differentiation), and
one ``dpotrf`` plus one ``dpotri`` of the same kernel matrix, all on one BLAS thread (as the pool's tasks run),
medians of ``repeats``, alternated.  ``reports/metrics/bench_gp.json``.
"""

import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np
import pandas as pd

from pipeline.common import config
from pipeline.common.atomic import write_json
from pipeline.common.peak import peak_rss_bytes
from pipeline.gp import sizing
from pipeline.gp.evaluate import score_run, summarise
from pipeline.gp.export import to_portable
from pipeline.gp.settings import GPVariant
from pipeline.gp.train import fit, hyperparameters
from pipeline.study.artifacts import load_arx
from pipeline.study.gp_training import planned

PATHS = ("cholesky", "cg")


def _median_seconds(fns, repeats):
    """Median wall time of each of ``fns``, called in turn ``repeats`` times (alternated, so a drift of the
    machine's speed reaches all alike)."""
    times = [[] for _ in fns]
    for _ in range(repeats):
        for t, f in zip(times, fns):
            t0 = time.perf_counter()
            f()
            t.append(time.perf_counter() - t0)
    return [float(np.median(t)) for t in times]


def evaluation_floor(frame, sizes, repeats, init):
    """Per size: one exact-objective evaluation against one ``dpotrf`` + ``dpotri`` of its matrix (seconds).

    The rows are every ``len(frame) // n``-th discrepancy row (all runs), the hyperparameters the training's start
    (``gp.exact.init``).  The floor is timed on a copy of the kernel matrix, less the copy.
    """
    import gpytorch
    import torch
    from scipy.linalg import lapack
    from threadpoolctl import threadpool_limits

    from pipeline.gp.discrepancy import INPUTS, TARGET
    from pipeline.gp.marginal import ExactObjective
    from pipeline.gp.models import build
    from pipeline.gp.train import initialise

    out = {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            for n in sizes:
                finite = frame[np.isfinite(frame[list(INPUTS) + [TARGET]]).all(axis=1)]
                rows = finite.iloc[np.linspace(0, len(finite) - 1, int(n)).round().astype(int)]
                X, y = rows[list(INPUTS)].to_numpy(float), rows[TARGET].to_numpy(float)
                x_t, y_t = torch.tensor(X), torch.tensor(y)
                model, likelihood = build("exact", x_t, y_t)
                initialise(model, likelihood, y, init)
                model.train()
                likelihood.train()
                objective = ExactObjective(X, y)
                s2, ls = float(model.covar_module.outputscale), float(model.covar_module.base_kernel.lengthscale)
                noise, mean = float(likelihood.noise), float(model.mean_module.constant)
                K = np.asfortranarray(s2 * np.exp(-0.5 * objective.D[0] / ls ** 2) + noise * np.eye(len(y)))
                reference = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)

                def factor_and_inverse():
                    L, _ = lapack.dpotrf(K.copy(order="F"), lower=1, overwrite_a=1)
                    lapack.dpotri(L, lower=1, overwrite_c=1)

                def through_gpytorch():
                    for q in model.parameters():
                        q.grad = None
                    (-reference(model(x_t), y_t)).backward()

                with gpytorch.settings.max_cholesky_size(len(y) + 1):
                    ev, floor, copy, auto = _median_seconds(
                        [lambda: objective.value_and_gradient(s2, ls, noise, mean), factor_and_inverse,
                         lambda: K.copy(order="F"), through_gpytorch], repeats)
                floor -= copy
                out[str(int(n))] = {"n": int(len(y)), "evaluation_seconds": ev, "floor_seconds": floor,
                                    "ratio": ev / floor, "gpytorch_autograd_seconds": auto,
                                    "gpytorch_ratio": auto / floor}
                print(f"bench-gp: n = {len(y):,}: exact objective {1e3 * ev:.1f} ms, dpotrf + dpotri "
                      f"{1e3 * floor:.1f} ms ({ev / floor:.2f}x the floor); gpytorch's autograd {1e3 * auto:.1f} ms")
    finally:
        torch.set_num_threads(threads)
    return out


def train_one(job):
    """Train in this (fresh) process; the portable GP's pieces, hyperparameters, time and peak memory."""
    X, y, v, seed = job
    res = fit(v, X, y, seed=seed)
    gp = to_portable("exact", res.model, res.likelihood, X)
    return {"gp": gp, "hyperparameters": hyperparameters(res.model, res.likelihood), "train_seconds": res.seconds,
            "evaluations": res.iterations, "converged": res.converged,
            "peak_rss_mb": peak_rss_bytes() / 2 ** 20}


def holdout(frame, table, gp, arx):
    per_run = {}
    for run_id, rows in frame[frame.split == "test"].groupby("run_id", sort=True):
        rows = rows.sort_values("time")
        u = table[table.run_id == run_id].sort_values("time").v_leader.to_numpy()
        per_run[run_id] = score_run(rows, gp, arx, u)
    return summarise(per_run)


def main(params):
    # timed as trained, without the health check (gp.health is not read)
    v = GPVariant.of("exact", config.section(params, "gp", "exact"),
                     memory_gb=config.section(params, "resources", "memory_gb"))
    seed = params["seed"]
    frame = pd.read_parquet(config.DISCREPANCY)
    table = pd.read_parquet(config.RUNS)
    arx = load_arx(config.section(params, "hv_model", "arx_source"))
    limit = config.section(params, "bench_gp", "max_points")
    cap = min(limit, v.max_points) if v.max_points and limit else (limit or v.max_points)
    knob = "bench_gp.max_points" if limit and cap == limit else "gp.exact.max_points"
    X, y, _, _ = planned(replace(v, max_points=cap), frame, seed, "bench_gp", timed=False, knob=knob)
    budget = sizing.budget_bytes(v.memory_gb)
    out = {"n_train": int(len(y)), "paths": {}}
    for path in PATHS:
        q = replace(v, max_cholesky_size=len(y) if path == "cholesky" else 0)
        est = sizing.estimate(q, X, y, seed=seed)
        sizing.check(est, budget, sizing.knobs("exact", budget, path))
        t0 = time.perf_counter()
        with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as pool:
            r = pool.submit(train_one, (X, y, q, seed)).result()
        wall = time.perf_counter() - t0
        scores = holdout(frame, table, r.pop("gp"), arx)
        out["paths"][path] = {**r, "wall_seconds": wall, "estimate": est.to_dict(),
                              "rmse_arx_gp_mean": scores["rmse_arx_gp_mean"], "nlpd_mean": scores["nlpd_mean"],
                              "coverage_2sigma_mean": scores["coverage_2sigma_mean"]}
        print(f"bench-gp: {path}: {est.line(budget)}; measured {r['train_seconds']:.1f} s, "
              f"peak {r['peak_rss_mb']:.0f} MB, hold-out RMSE {scores['rmse_arx_gp_mean']:.4f} m/s")
    dense, cg = out["paths"]["cholesky"], out["paths"]["cg"]
    out["cg_vs_cholesky"] = {
        "rmse_relative": cg["rmse_arx_gp_mean"] / dense["rmse_arx_gp_mean"] - 1.0,
        "hyperparameters_relative": {k: float(np.ravel(cg["hyperparameters"][k])[0] / np.ravel(dense["hyperparameters"][k])[0] - 1.0)
                                     for k in ("outputscale", "lengthscale", "noise")},
        "time_ratio": cg["train_seconds"] / dense["train_seconds"],
        "memory_ratio": cg["peak_rss_mb"] / dense["peak_rss_mb"]}
    ev = config.section(params, "bench_gp", "evaluation")
    out["evaluation"] = evaluation_floor(frame, ev["sizes"], int(ev["repeats"]), v.init)
    write_json(config.BENCH_GP_METRICS, out)
    return out
