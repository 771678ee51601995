"""Knowing a GP's size before paying for it: the memory estimate against a measured evaluation, the refusal of
what cannot fit, the exact GP's stratified subset, and conjugate gradients against dense Cholesky."""

import json
import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import yaml
from helpers import REPO

from pipeline.gp import sizing
from pipeline.gp.export import to_portable
from pipeline.gp.settings import GPVariant
from pipeline.gp.train import fit, hyperparameters

MEASURE = textwrap.dedent("""
    import json, sys
    import numpy as np
    from pipeline.common.peak import peak_rss_bytes
    from pipeline.gp.settings import GPVariant
    from pipeline.gp.train import fit
    n, path = int(sys.argv[1]), sys.argv[2]
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 30, (n, 2))
    y = np.sin(X[:, 0] / 3) + 0.1 * rng.standard_normal(n)
    p = {"optimizer": "adam", "lr": 0.05, "iterations": 3 if path == "cholesky" else 1, "tolerance": 0.0, "init": {},
         "max_cholesky_size": n if path == "cholesky" else 0}
    before = peak_rss_bytes()   # VmHWM: ru_maxrss would carry pytest's own peak across exec
    fit(GPVariant.of("exact", p), X, y, seed=0)
    after = peak_rss_bytes()
    print(json.dumps({"before": before, "after": after}))
""")


@pytest.mark.parametrize("path,n", [pytest.param("cholesky", 1500, marks=pytest.mark.slow),
                                    pytest.param("cholesky", 3500, marks=pytest.mark.slow),
                                    pytest.param("cg", 4000, marks=pytest.mark.slow)])
def test_memory_estimate_matches_the_allocation_of_a_real_evaluation(path, n):
    out = subprocess.run([sys.executable, "-c", MEASURE, str(n), path], capture_output=True, text=True, check=True,
                         cwd=REPO)
    m = json.loads(out.stdout.strip().splitlines()[-1])
    # peak growth over the real training's optimiser steps: three, one on the CG path (each of its evaluations
    # holds the same buffers, and one takes 15 s)
    measured = m["after"] - m["before"]
    estimated = sizing.training_bytes("exact", n, path=path) - sizing.PROCESS_BYTES
    # the estimate may be generous (it is for refusing what cannot fit), never short by more than a little.  Since the
    # exact GP's gradient is computed in closed form (pipeline/gp/marginal.py) training holds fewer N x N buffers than
    # the autograd path the constants were measured on: 0.48 to 0.84 of the estimate at 1,500 rows, 0.73 at 3,500
    assert 0.35 * estimated < measured < 1.15 * estimated, (measured / 2 ** 20, estimated / 2 ** 20)


def test_subset_keeps_every_runs_share_and_is_deterministic():
    runs = np.repeat(["a", "b", "c"], [600, 300, 100])
    idx = sizing.stratified_subset(runs, 100)
    assert len(idx) == 100 and np.all(np.diff(idx) > 0)
    assert [int((runs[idx] == r).sum()) for r in "abc"] == [60, 30, 10]
    assert np.array_equal(idx, sizing.stratified_subset(runs[::-1][::-1], 100))
    picked_a = idx[runs[idx] == "a"]
    assert np.all(np.diff(picked_a) == 10)          # evenly spread over the run, not its beginning
    assert np.array_equal(sizing.stratified_subset(runs, None), np.arange(1000))
    assert np.array_equal(sizing.stratified_subset(runs, 5000), np.arange(1000))


@pytest.mark.parametrize("gib", [0.45, 0.9, 3.0, 20.0])
def test_largest_subset_within_a_budget_inverts_the_estimate(gib):
    budget = gib * 2 ** 30
    n = sizing.max_points_within(budget)
    assert sizing.training_bytes("exact", n) <= budget                    # it fits,
    assert sizing.training_bytes("exact", int(1.02 * n) + 1) > budget     # and is within 2 % of the largest that does


def wavy(n, seed):
    """A seeded problem whose lengthscale and noise the data determine (a few lengthscales across the inputs)."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 20, (n, 2))
    f = np.sin(X[:, 0] / 1.5) + np.cos(X[:, 1] / 1.5)
    return X, f + 0.5 * rng.standard_normal(n)


@pytest.mark.slow
def test_conjugate_gradients_give_dense_choleskys_fit():
    """The scalable path (CG + Lanczos, fixed probes) against dense Cholesky from the same start and seed.

    Hold-out accuracy and predictions agree closely; the noise and lengthscale, which the data pin down,
    agree within a few per cent.  Outputscale and constant mean lie on a flat ridge of the likelihood and are
    not compared (they trade off without changing the predictions)."""
    X, y = wavy(1500, 1)
    Xt, yt = wavy(500, 2)
    p = {"optimizer": "lbfgs", "lr": 1.0, "iterations": 30, "tolerance": 1e-6,
         "init": {"lengthscale": 5.0, "noise_fraction": 0.1}, "cg_tolerance": 0.001, "max_preconditioner_size": 0,
         "num_trace_samples": 30, "lanczos_iterations": 50}
    runs = {}
    for path, limit in (("dense", 100_000), ("cg", 0)):
        res = fit(GPVariant.of("exact", {**p, "max_cholesky_size": limit}), X, y, seed=0)
        mean = to_portable("exact", res.model, res.likelihood, X).predict(Xt)[0]
        runs[path] = (hyperparameters(res.model, res.likelihood), mean)
    (hd, md), (hc, mc) = runs["dense"], runs["cg"]
    rmse = {k: np.sqrt(np.mean((m - yt) ** 2)) for k, m in (("dense", md), ("cg", mc))}
    assert rmse["cg"] == pytest.approx(rmse["dense"], rel=0.005)
    assert np.sqrt(np.mean((mc - md) ** 2)) < 0.1 * 0.5            # the two predictors, against the noise sd
    assert hc["noise"] == pytest.approx(hd["noise"], rel=0.03)
    assert hc["lengthscale"][0] == pytest.approx(hd["lengthscale"][0], rel=0.10)
    # fixed probes: the same seed, the same model.  One L-BFGS step (up to 20 evaluations) on a third of the rows
    # shows it: probes drawn afresh would move the first evaluation already
    short = {**p, "max_cholesky_size": 0, "iterations": 1}
    first, again = (fit(GPVariant.of("exact", short), X[:500], y[:500], seed=0) for _ in range(2))
    assert len(first.losses) > 1
    assert hyperparameters(again.model, again.likelihood) == hyperparameters(first.model, first.likelihood)


def run_cli(work, *args):
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "pipeline", *args], cwd=work, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(REPO), "MLFLOW_TRACKING_URI":
                              f"sqlite:///{work / 'mlflow.db'}"})
    return out, time.perf_counter() - t0


def test_a_gp_that_cannot_fit_is_refused_at_once_and_nothing_is_touched(small_study):
    work, params = small_study
    params = json.loads(json.dumps(params))
    params["resources"]["memory_gb"] = 0.05
    (work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    earlier = work / "models" / "gp" / "exact" / "portable.json"
    earlier.parent.mkdir(parents=True, exist_ok=True)
    earlier.write_text('{"earlier": true}')
    out, seconds = run_cli(work, "train_gp", "--variant", "exact")
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert lines[0].startswith("error: train_gp@exact: exact on ")
    assert "resources.memory_gb" in lines[0]
    assert "GiB" in lines[0] and "the budget is 0.1 GiB" in lines[0] 
    assert earlier.read_text() == '{"earlier": true}'
    assert not (work / "reports" / "metrics" / "gp" / "exact.json").exists()
    # refused before torch, gpytorch or mlflow are imported (what makes it take about a second)
    probe = ("import sys; from pipeline import cli; rc = cli.main(['-q', 'train_gp', '--variant', 'exact']); "
             "print(rc, sorted(m for m in ('torch', 'gpytorch', 'mlflow') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", probe], cwd=work, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    assert out.stdout.split("\n")[0] == "1 []", out.stdout + out.stderr


@pytest.mark.slow
def test_exact_gp_on_a_subset_says_so_in_its_metrics(small_study, monkeypatch):
    from pipeline.stages import train_gp

    work, params = small_study
    params = json.loads(json.dumps(params))
    params["gp"]["exact"].update(max_points=300, iterations=3)
    params["gp"]["latency_repeats"] = 3
    monkeypatch.chdir(work)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{work / 'mlflow.db'}")
    m = train_gp.main(params, "exact")
    assert m["n_train"] == 300 and m["subset"] is True and m["n_available"] > 300
    assert m["size_estimate"]["n"] == 300 and m["size_estimate"]["path"] == "cholesky"
    assert np.isfinite(m["size_estimate"]["seconds_per_step"])
