"""The README's first session end to end: ``dvc repro``, the README's add-dataset command, ``dvc repro`` again.

The repository is copied at a small Monte-Carlo size; the add-dataset command is read from README.md, so that
the test follows the README when it changes.  The added driver (the shipped 30 Hz example log) has one test run
and no positions: no spacing model ever saw it, and its leave-one-driver-out fold faces the pooled
gap-predicting controller (issue 41: before, the Monte Carlo stopped on the fold's missing residual model).
Beside it, in the same second ``dvc repro``, two other shapes of a new driver: train runs only (with
positions), and a single run without a scenario label.
"""

import json
import os
import shlex
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import yaml

from helpers import BIN, REPO, copy_repository
from pipeline.hv.simulator import G1_LIKE_PROFILES, DriverModel, simulate_run
from pipeline.hv.spacing import Spacing
from pipeline.hv.tf import HumanTF


def driver_csv(path, scenario, seed, positions=True):
    """One simulated run of a human who answers the gap, as a CSV of time, velocities (and positions)."""
    model = DriverModel(tf=HumanTF(K=1.0, Tz=4.0, gamma=0.8, Tw=3.0, Td=0.7), param_cv=0.05, td_sd=0.05,
                        distraction_rate=0.0, disturbance_sd=0.2, noise_sd=0.05)
    log, _ = simulate_run(G1_LIKE_PROFILES[scenario], model, np.random.default_rng(seed), duration=120.0,
                          spacing=Spacing(k_g=0.2, g0=10.0, h=1.2))
    cols = {"time": log[:, 0], "v_leader": log[:, 4], "v_follower": log[:, 7]}
    if positions:
        cols.update(p_leader=log[:, 6], p_follower=log[:, 9])
    pd.DataFrame(cols).to_csv(path, index=False)
    return path


def readme_add_dataset():
    """The README's add-dataset command (its continuation lines joined), as an argument list."""
    text = (REPO / "README.md").read_text()
    block = text.split("Then add a driver", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    joined = block.replace("\\\n", " ")
    lines = [ln.strip() for ln in joined.splitlines() if ln.strip().startswith("python -m pipeline add-dataset")]
    assert len(lines) == 1, block
    args = shlex.split(lines[0])
    return [sys.executable] + args[1:]


def share_numba_cache(work):
    """Let the copy reuse this checkout's compiled kernels: numba keeps them in ``pipeline/<pkg>/__pycache__`` and
    reuses them while the source's mtime and size are the same (as .ci/run does for its G1 worktree)."""
    for src in (REPO / "pipeline").rglob("*.py"):
        shutil.copystat(src, work / src.relative_to(REPO))
    for pkg in [REPO / "pipeline"] + [d for d in (REPO / "pipeline").iterdir() if d.is_dir()]:
        if pkg.name == "__pycache__" or not (pkg / "__init__.py").exists():
            continue
        cache = pkg / "__pycache__"
        cache.mkdir(exist_ok=True)
        target = work / pkg.relative_to(REPO) / "__pycache__"
        shutil.rmtree(target, ignore_errors=True)
        target.symlink_to(cache, target_is_directory=True)


def small(params):
    """The study at a small size: what the stages do with a new driver is tested, not the study's numbers."""
    params["data"]["dataset"] = "default"
    params["identify"].update(n_starts=2, max_nfev=100)
    params["identify"]["groups"]["n_starts"] = 1
    params["identify_spacing"].update(n_starts=1, max_nfev=60)
    params["identify_spacing"]["bootstrap"]["resamples"] = 2
    params["gp"]["exact"]["max_points"] = 500
    params["gp"]["sparse"]["iterations"] = 50
    params["gp"]["svgp"].update(epochs=3, max_steps=60)
    params["gp"]["latency_repeats"] = 5
    mc = params["montecarlo"]
    mc.update(rollouts=6, chunk=6, bootstrap_resamples=100)   # rollout i of a lodo plant meets driver i mod 6
    mc["sweep"].update(rollouts=2, p_def=[0.9, 0.95])
    mc["compare"]["rollouts"] = 2
    params["mpc"]["duration"] = 20.0
    return params


def run(work, *cmd):
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}", "PYTHONPATH": str(work)}
    return subprocess.run(list(cmd), cwd=work, env=env, capture_output=True, text=True, timeout=1800)


@pytest.mark.slow
def test_readme_first_session_adds_a_test_only_driver(tmp_path):
    work = copy_repository(tmp_path / "repo")
    share_numba_cache(work)
    params = small(yaml.safe_load((work / "params.yaml").read_text()))
    (work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    assert run(work, "git", "init", "-q").returncode == 0
    first = run(work, str(BIN / "dvc"), "repro")
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    before = json.loads((work / "models/plants/summary.json").read_text())
    assert "SD" not in before["drivers"]

    added = run(work, *readme_add_dataset())
    assert added.returncode == 0, added.stdout + added.stderr
    # beside it, the other shapes of a new driver (one `dvc repro` for all three, to keep the test short): one
    # with train runs only (two runs with positions), one with a single run and no scenario label (velocities
    # only, so in the train split by default)
    for n, scenario in enumerate((1, 2)):
        path = driver_csv(tmp_path / f"tr_{scenario}.csv", scenario, seed=40 + n)
        out = run(work, sys.executable, "-m", "pipeline", "add-dataset", str(path), "--driver", "TR",
                  "--scenario", str(scenario), "--split", "train")
        assert out.returncode == 0, out.stdout + out.stderr
    path = driver_csv(tmp_path / "one.csv", 3, seed=50, positions=False)
    out = run(work, sys.executable, "-m", "pipeline", "add-dataset", str(path), "--driver", "ONE")
    assert out.returncode == 0, out.stdout + out.stderr
    again = run(work, str(BIN / "dvc"), "repro")
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]

    summary = json.loads((work / "models/plants/summary.json").read_text())
    assert summary["drivers"] == ["ONE", "SA", "SB", "SC", "SD", "TR"]
    # SD and ONE have velocities only: their velocity-only folds are trained without them, their gap folds are
    # the pooled gap-predicting controller (no spacing model saw them)
    for d in ("SD", "ONE"):
        assert f"lodo/{d}/plant" in summary["models"] and "same_as" not in summary["models"][f"lodo/{d}/controller"]
        assert summary["models"][f"lodo_gap/{d}/controller"]["same_as"] == "own_gap/controller"
        assert not (work / f"models/plants/lodo_gap/{d}").exists()   # no second copy of the pooled model
    assert summary["pooled_folds"] == {"lodo_gap": ["ONE", "SD"]}
    assert "same_as" not in summary["models"]["lodo_gap/TR/controller"] and "lodo_gap/TR" in summary["models"]
    residuals = json.loads((work / "models/plants/residuals.json").read_text())
    assert residuals["gap"]["lodo"]["SD"]["rho"] == residuals["gap"]["pooled"]["rho"]
    assert residuals["gap"]["lodo"]["SA"]["rho"] != residuals["gap"]["pooled"]["rho"]   # a fold of its own
    runs = pd.read_parquet(work / "data_processed/runs.parquet")
    one = runs[runs.driver == "ONE"]
    assert one.run_id.nunique() == 1 and set(one.split) == {"train"} and set(one.scenario) == {"0"}
    assert set(runs[runs.driver == "SD"].split) == {"test"} and set(runs[runs.driver == "TR"].split) == {"train"}
    spacing = json.loads((work / "models/spacing.json").read_text())
    assert "TR" in spacing["drivers"] and "TR" not in spacing["held_out"]   # no run outside its train runs
    population = json.loads((work / "reports/metrics/population.json").read_text())
    assert population["drivers"] == 6 and set(population["table"]) == set(summary["drivers"])
    mc = json.loads((work / "reports/metrics/montecarlo.json").read_text())
    # every plant and controller ran, the lodo plant's rollouts meeting the drivers in turn
    assert mc["results"]["braking"]["lodo"]["gp_ar1_gap"]["rollouts"] == params["montecarlo"]["rollouts"]
    report = (work / "reports/report.md").read_text()
    assert "`ONE`, `SD` have no run with positions" in report
