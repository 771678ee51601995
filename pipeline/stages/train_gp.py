"""Stage ``train_gp@<variant>``: train, export, evaluate and track one GP variant.

Writes ``models/gp/<variant>/`` (``state_dict.pt`` + ``rebuild.npz`` +
``model.json`` to rebuild the gpytorch model, ``portable.npz``/``portable.json``
for torch-free prediction), ``reports/metrics/gp/<variant>.json`` and the
Fig. 3-style figures in ``reports/figures/gp/<variant>/``, then logs one MLflow run:
its duration spans the stage (data, training, evaluation, files), its dataset
inputs are the training rows of the discrepancy table and the test runs, and its
model is the variant as a pyfunc (:mod:`pipeline.tracking.pyfunc`), loadable by run id.
"""

import json
import logging
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.common import config
from pipeline.tracking import views as mlviews
from pipeline.tracking import runs as mlruns
from pipeline.common.atomic import Staged, file_digest
from pipeline.common.errors import PipelineError
from pipeline.gp.discrepancy import INPUTS, TARGET, training_arrays
from pipeline.gp.evaluate import one_step, score_run, summarise
from pipeline.gp.variants import VARIANTS
from pipeline.common.progress import progress
from pipeline.gp.settings import GPVariant
from pipeline.study.gp_training import planned, with_resolution

log = logging.getLogger(__name__)

# torch, gpytorch, python-control, matplotlib and mlflow are imported once the size check has passed
# (and the runs table read): a configuration that cannot fit is refused without paying for them


def state_dict_bytes(module):
    """``module.state_dict()`` as ``torch.save`` bytes, the same for the same weights.

    Saved through a buffer: saved to a path, the archive is named after the file, and the
    temporary name of an atomic write made every ``state_dict.pt`` differ (so that DVC reran
    everything downstream of an unchanged model).
    """
    import io

    import torch

    buf = io.BytesIO()
    torch.save(module.state_dict(), buf)
    return buf.getvalue()


def latency(gp, a, repeats):
    """Median wall time (ms) of one single-point predict call, and of a 1000-point batch."""
    single = []
    for i in range(repeats):
        t0 = time.perf_counter()
        gp.predict(a[i % len(a)])
        single.append(time.perf_counter() - t0)
    batch = a[np.arange(1000) % len(a)]
    t0 = time.perf_counter()
    gp.predict(batch)
    return {"predict_latency_ms_single_median": 1e3 * float(np.median(single)),
            "predict_latency_ms_batch1000": 1e3 * (time.perf_counter() - t0)}


def with_holdout(health, scores):
    """``health`` (:func:`pipeline.gp.train.fit`'s record) with the hold-out sign: the ARX+GP's mean one-step RMSE
    on the test runs above the ARX's alone (``holdout`` among the final flags; not refitted: the test runs
    choose nothing)."""
    health = {**health, "final": {**health["final"], "flags": list(health["final"]["flags"])}}
    worse = scores["rmse_arx_gp_mean"] > scores["rmse_arx_mean"]
    health["final"]["holdout_rmse_ratio"] = scores["rmse_arx_gp_mean"] / scores["rmse_arx_mean"]
    if worse:
        health["final"]["flags"].append("holdout")
    health["degenerate"] = bool(health["final"]["flags"])
    health["final"]["degenerate"] = health["degenerate"]
    return health


#: the exact variant is scored on other drivers up to this many training rows (a dense Cholesky per fold)
CHOLESKY_ROWS = 10_000


def leave_drivers_out(variant, res, gp, X, y, X_all, y_all, frame, index, table, folds):
    """:func:`pipeline.gp.grouped.grouped_scores` of the trained variant on its training rows, folds of whole drivers."""
    from pipeline.gp.grouped import grouped_scores
    from pipeline.gp.train import hyperparameters

    if variant == "exact" and len(X) > CHOLESKY_ROWS:   # a dense solve per fold would not fit: not scored
        return {"rmse": None, "nlpd": None, "folds": 0, "per_fold": {},
                "skipped": f"exact on {len(X):,} rows: a dense solve per fold is above {CHOLESKY_ROWS:,} rows"}
    driver_of = table.groupby("run_id").driver.first()
    drivers = frame[frame.train_sample].run_id.map(driver_of).to_numpy()   # of X_all's rows: scored on them all
    return grouped_scores(variant, hyperparameters(res.model, res.likelihood), X, y, drivers[index],
                          Z=None if variant == "exact" else gp.Z, k=folds, evaluate=(X_all, y_all, drivers))


def hp_flat(hp):
    """Hyperparameters as scalars (``lengthscale_0``, ``lengthscale_1`` under ARD)."""
    out = {}
    for k, v in hp.items():
        if isinstance(v, list):
            out.update({f"{k}_{i}": x for i, x in enumerate(v)} if len(v) > 1 else {k: v[0]})
        else:
            out[k] = v
    return out


def evaluate(frame, table, gp, arx):
    """Per-test-run metrics and the rows needed for figures."""
    per_run, curves = {}, {}
    for run_id, rows in frame[frame.split == "test"].groupby("run_id", sort=True):
        rows = rows.sort_values("time")
        u = table[table.run_id == run_id].sort_values("time").v_leader.to_numpy()
        per_run[run_id] = score_run(rows, gp, arx, u)
        curves[run_id] = (rows, *one_step(rows, gp))
    return per_run, curves


def gp_views():
    """The ``hv-discrepancy`` Runs view: the variants as rows, hold-out accuracy, time, data and model as columns."""
    cols = [mlviews.attribute_column(a) for a in ("Duration", "Dataset", "Source", "Version", "Models")]
    cols += [mlviews.param_column("variant"), mlviews.tag_column("gp_health")]
    cols += [mlviews.metric_column(m) for m in ("rmse_arx_gp_mean", "rmse_arx_mean", "coverage_2sigma_mean",
                                                 "nlpd_mean", "train_seconds", "n_train", "degenerate", "grouped_rmse")]
    return mlviews.View(key="gp-variants", name="GP variants: hold-out accuracy", columns=cols,
                         order_by=mlviews.metric_column("rmse_arx_gp_mean"), ascending=True,
                         bar_charts=["rmse_arx_gp_mean", "coverage_2sigma_mean", "train_seconds"])


def model_spec(npz, json_path, example):
    """The pyfunc model of one variant (:mod:`pipeline.tracking.pyfunc`): signature, example and requirements."""
    import mlflow
    import scipy
    from mlflow.models import ModelSignature
    from mlflow.types import ColSpec, Schema

    from pipeline.tracking import pyfunc as mlflow_gp

    signature = ModelSignature(inputs=Schema([ColSpec("double", c) for c in mlflow_gp.INPUTS]),
                               outputs=Schema([ColSpec("double", c) for c in mlflow_gp.OUTPUTS]))
    reqs = [f"mlflow=={mlflow.__version__}", f"numpy=={np.__version__}", f"scipy=={scipy.__version__}",
            f"pandas=={pd.__version__}"]
    return mlruns.Model(code=Path(mlflow_gp.__file__), artifacts={"portable_npz": npz, "portable_json": json_path},
                          signature=signature, input_example=example, pip_requirements=reqs)


def main(params, variant):
    started = time.time()
    if variant not in VARIANTS:
        raise PipelineError(f"unknown GP variant {variant!r}; use one of {', '.join(VARIANTS)}")
    v = GPVariant.from_params(params, variant)
    p = v.section          # as written in params.yaml: stored in model.json and logged to MLflow
    seed = params["seed"]
    frame = pd.read_parquet(config.DISCREPANCY)
    X, y, index, est = planned(v, frame, seed, f"train_gp@{variant}")
    table = pd.read_parquet(config.RUNS)
    from pipeline.report import figures as plots
    from pipeline.study.artifacts import load_arx
    from pipeline.gp.export import to_portable
    from pipeline.gp.train import device_of, fit, hyperparameters

    try:
        device_of(v)
    except ValueError as e:
        raise PipelineError(f"params.yaml: gp.{variant}.device: {e}") from None
    arx = load_arx(config.section(params, "hv_model", "arx_source"))
    from pipeline.gp.health import verdict

    X_all, y_all = training_arrays(frame)       # every training row (X, y: the variant's, a subset for exact)
    res = fit(with_resolution(v, X_all), X, y, seed=seed, progress=progress, where=f"train_gp@{variant}")
    gp = to_portable(variant, res.model, res.likelihood, X)
    per_run, curves = evaluate(frame, table, gp, arx)
    test_inputs = frame[frame.split == "test"][["vh_prev", "vl_prev"]].to_numpy()
    scores = summarise(per_run)
    health = with_holdout(res.health, scores)
    grouped = leave_drivers_out(variant, res, gp, X, y, X_all, y_all, frame, index, table,
                                config.section(params, "gp", "selection", "folds"))
    if health["degenerate"]:
        log.warning("train_gp@%s: %s", variant, verdict(health))
    metrics = {
        **scores, "health": health, "grouped": grouped, "train_seconds": res.seconds, "iterations": res.iterations,
        "converged": res.converged, "n_train": int(len(y)), "n_available": est.n_available,
        "subset": bool(est.n < est.n_available), "size_estimate": est.to_dict(), "final_loss": res.losses[-1],
        **latency(gp, test_inputs, config.section(params, "gp", "latency_repeats")),
        "hyperparameters": hyperparameters(res.model, res.likelihood), "per_run": per_run,
        "variance_convention": "coverage and NLPD use latent + noise variance",
    }
    out_dir = config.GP_MODELS / variant
    fig_dir = config.FIGURES / "gp" / variant
    metrics_path = config.GP_METRICS_DIR / f"{variant}.json"
    with Staged() as out:
        out.path(out_dir / "state_dict.pt").write_bytes(state_dict_bytes(res.model))
        out.path(out_dir / "likelihood_state_dict.pt").write_bytes(state_dict_bytes(res.likelihood))
        with open(out.path(out_dir / "rebuild.npz"), "wb") as f:
            inducing = gp.Z if variant != "exact" else np.empty((0, X.shape[1]))
            np.savez(f, train_x=X, train_y=y, inducing=inducing)
        out.json(out_dir / "model.json", {"variant": variant, "params": p, "seed": seed, "n_train": int(len(y)),
                                          "hyperparameters": metrics["hyperparameters"],
                                          "rebuild": "pipeline.gp.export.load_gpytorch(directory)"})
        gp.save_to(out.path(out_dir / "portable.npz"), out.path(out_dir / "portable.json"))
        figures = []
        for run_id, (rows, pred, var) in curves.items():
            half = 2.0 * np.sqrt(var)
            fig = plots.velocity_traces(
                rows.time.to_numpy(), rows.v_follower.to_numpy(),
                {f"ARX, RMSE {per_run[run_id]['rmse_arx']:.2f}": rows.v_arx.to_numpy(),
                 f"ARX+GP ({variant}), RMSE {per_run[run_id]['rmse_arx_gp']:.2f}": pred},
                title=f"{run_id}: ARX vs ARX+GP ({variant})", band=(pred, half, "ARX+GP +/- 2 sigma"))
            plots.save(fig, out.path(fig_dir / f"{run_id}.png"))
            figures.append(fig_dir / f"{run_id}.png")
        out.json(out_dir / "health.json", health)
        out.json(metrics_path, metrics)
    arx_data = json.loads(config.ARX_JSON.read_text())
    source = config.section(params, "hv_model", "arx_source")
    mlruns.log_run(
        experiment=config.section(params, "gp", "experiment"), run_name=f"gp-{variant}",
        params={"variant": variant, "kernel": "SE (eq. 5)", **p, "seed": seed,
                "subsample": config.section(params, "gp_data", "subsample"), "arx_source": source,
                "arx_c": arx_data[source]["c"], "arx_b": arx_data[source]["b"],
                "data_md5": file_digest(config.DISCREPANCY, "md5"), "dataset": config.section(params, "data", "dataset")},
        metrics={k: v for k, v in metrics.items() if k not in ("per_run", "hyperparameters", "health", "grouped")}
        | {"degenerate": float(health["degenerate"]), "refit": float(health["refit"])}
        | ({"grouped_rmse": grouped["rmse"], "grouped_nlpd": grouped["nlpd"]} if grouped["rmse"] is not None else {})
        | {f"{r}.{k}": v for r, m in per_run.items() for k, v in m.items()}
        | {f"hp.{k}": v for k, v in hp_flat(metrics["hyperparameters"]).items()},
        series={"train_loss": res.losses},
        artifacts=[metrics_path, *figures],
        tags={"stage": f"train_gp@{variant}", "training_set": (
            f"stratified subset: {est.n} of {est.n_available} points (gp.{variant}.max_points)"
            if est.n < est.n_available else f"all {est.n} points"), "linear_algebra": est.path,
              "gp_health": verdict(health)},
        source="pipeline/stages/train_gp.py", entry_point=f"train_gp@{variant}",
        start_time=started,
        datasets=[mlruns.Dataset(config.DISCREPANCY, "discrepancy", "training",
                                   frame[frame.train_sample][["run_id", "time", *INPUTS, TARGET]]
                                   .iloc[index].reset_index(drop=True), targets=TARGET),
                  mlruns.Dataset(config.RUNS, "test-runs", "evaluation",
                                   table[table.split == "test"].reset_index(drop=True))],
        model=model_spec(out_dir / "portable.npz", out_dir / "portable.json",
                         frame[frame.split == "test"][list(INPUTS)].head(5).reset_index(drop=True)),
        view=gp_views(),
    )
    return metrics
