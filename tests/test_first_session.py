"""The README's first session end to end: ``dvc repro``, the README's add-dataset command, ``dvc repro`` again.

The repository is copied at a small Monte-Carlo size; the add-dataset command is read from README.md, so that
the test follows the README when it changes.  The added driver (the shipped 30 Hz example log) has one test run
and no positions: no spacing model ever saw it, and its leave-one-driver-out fold faces the pooled
gap-predicting controller (issue 41: before, the Monte Carlo stopped on the fold's missing residual model).
"""

import json
import os
import shlex
import shutil
import subprocess
import sys

import pytest
import yaml

from conftest import BIN, REPO, copy_repository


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
    mc.update(rollouts=4, chunk=4, bootstrap_resamples=100)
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
    again = run(work, str(BIN / "dvc"), "repro")
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]

    summary = json.loads((work / "models/plants/summary.json").read_text())
    assert summary["drivers"] == ["SA", "SB", "SC", "SD"]
    # SD has velocities only: the velocity-only fold is trained without it, the gap fold is the pooled controller
    assert "lodo/SD/plant" in summary["models"] and "lodo/SD/controller" in summary["models"]
    assert "same_as" not in summary["models"]["lodo/SD/controller"]
    assert summary["pooled_folds"] == {"lodo_gap": ["SD"]}
    assert summary["models"]["lodo_gap/SD/controller"]["same_as"] == "own_gap/controller"
    assert not (work / "models/plants/lodo_gap/SD").exists()   # no second copy of the pooled model
    residuals = json.loads((work / "models/plants/residuals.json").read_text())
    assert residuals["gap"]["lodo"]["SD"]["rho"] == residuals["gap"]["pooled"]["rho"]
    assert residuals["gap"]["lodo"]["SA"]["rho"] != residuals["gap"]["pooled"]["rho"]   # a fold of its own
    mc = json.loads((work / "reports/metrics/montecarlo.json").read_text())
    # the lodo plant's rollouts meet every driver in turn (rollout i: driver i mod 4), SD included
    assert mc["results"]["braking"]["lodo"]["gp_ar1_gap"]["rollouts"] == params["montecarlo"]["rollouts"]
    report = (work / "reports/report.md").read_text()
    assert "SD" in report and "own_gap/controller" in report
