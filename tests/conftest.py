import os
import shutil
import subprocess
from pathlib import Path

import sys

import numpy as np
import pandas as pd
import pytest
import scipy.io
import yaml

from pipeline import paper
from pipeline.data.quality import resample
from pipeline.gp.portable import PortableGP
from pipeline.hv.simulator import G1_LIKE_PROFILES, DriverModel, simulate_run
from pipeline.hv.tf import HumanTF

REPO = Path(__file__).resolve().parents[1]
G1_SHA256 = paper.G1_SHA256
BIN = Path(sys.executable).parent
#: eq. (11) discretised at T = 0.1 s: the HV model of the controller tests
ARX = HumanTF(**paper.EQ11).discretise(paper.T)
#: a human far from eq. (11), the ground truth of the identification tests
TRUTH = HumanTF(K=0.85, Tz=3.0, gamma=0.5, Tw=1.5, Td=1.0)


def copy_repository(work):
    """Copy the repository's tracked and untracked (not ignored) files into ``work``, without the dataset manifest."""
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                           capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        if (REPO / f).is_file() and not f.startswith("data_raw/manifest"):
            (work / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(REPO / f, work / f)
    return work


def g1_path():
    """G1.mat from $G1_MAT, data_raw/ or ../shared/data/ (as in CI)."""
    for cand in (os.environ.get("G1_MAT"), REPO / "data_raw" / "G1.mat", REPO.parent / "shared" / "data" / "G1.mat"):
        if cand and Path(cand).is_file():
            return Path(cand)
    return None


@pytest.fixture(scope="session")
def g1():
    path = g1_path()
    if path is None:
        pytest.skip("G1.mat not found (set G1_MAT, or place it at data_raw/G1.mat or ../shared/data/G1.mat)")
    return path


def g1_like_log(n=200, dt=0.1, seed=0):
    """A short, clean 11-column log in the G1 layout (for bad-input tests)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    v = 10 + np.sin(t / 3.0)
    log = np.zeros((n, 11))
    log[:, 0] = t
    log[:, 1] = v + 0.5
    log[:, 4] = v
    log[:, 7] = v - 0.3 + 0.01 * rng.standard_normal(n)
    log[:, 6] = 20 + np.cumsum(v) * dt
    log[:, 9] = np.cumsum(log[:, 7]) * dt
    return log


def write_mat(path, runs):
    with open(path, "wb") as f:
        scipy.io.savemat(f, runs)
    return path


#: largest |QP control - IPOPT control| accepted on the same state (IPOPT's own tolerance is 1e-8 on its scaled KKT
#: conditions; the QP engine's KKT tolerance is qp_tol = 1e-9)
CONTROL_TOL = 1e-5


def make_gp(seed=0):
    """A sparse-form GP with 25 support points; A = K_ZZ^{-1}/2 keeps the variance positive."""
    rng = np.random.default_rng(seed)
    g = np.linspace(0.0, 30.0, 5)
    Z = np.array([(a, b) for a in g for b in g])
    ls = np.array([6.0, 8.0])
    s2 = 0.8
    d = (Z[:, None, :] - Z[None, :, :]) / ls
    K = s2 * np.exp(-0.5 * (d**2).sum(-1)) + 1e-8 * np.eye(len(Z))
    return PortableGP("sparse", Z=Z, w=0.05 * rng.standard_normal(len(Z)), mean_constant=0.1, outputscale=s2,
                      lengthscale=ls, noise=0.05, A=0.5 * np.linalg.inv(K))


def make_exact_gp(seed=1):
    """An exact-form GP (Cholesky factor of K + sigma^2 I) on 49 support points."""
    rng = np.random.default_rng(seed)
    g = np.linspace(0.0, 30.0, 7)
    Z = np.array([(a, b) for a in g for b in g])
    ls, s2, noise = np.array([4.0, 5.0]), 0.9, 0.2
    d = (Z[:, None, :] - Z[None, :, :]) / ls
    K = s2 * np.exp(-0.5 * (d**2).sum(-1))
    L = np.linalg.cholesky(K + noise * np.eye(len(Z)))
    return PortableGP("exact", Z=Z, w=0.1 * rng.standard_normal(len(Z)), mean_constant=0.2, outputscale=s2,
                      lengthscale=ls, noise=noise, L=L)


def simulated_table(model, drivers=4, seed=7):
    frames = []
    ss = np.random.SeedSequence(seed)
    for s, child in zip((1, 2), ss.spawn(2)):
        for d, rng in enumerate(np.random.default_rng(child).spawn(drivers)):
            log, _ = simulate_run(G1_LIKE_PROFILES[s], model, rng, duration=180.0)
            raw = pd.DataFrame({"time": log[:, 0], "v_leader": log[:, 4], "v_follower": log[:, 7]})
            grid, valid = resample(raw, np.ones(len(raw), bool), 0.1)
            grid["valid"] = valid
            grid["run_id"], grid["scenario"], grid["split"] = f"r{s}{d}", str(s), "train"
            frames.append(grid)
    return pd.concat(frames, ignore_index=True)


def five_drivers():
    frames = []
    for i in range(5):
        model = DriverModel(tf=TRUTH, param_cv=0.1, td_sd=0.05, distraction_rate=0.0, disturbance_sd=0.05,
                            noise_sd=0.02)
        t = simulated_table(model, drivers=1, seed=30 + i)
        t["run_id"] = f"D{i}_" + t["run_id"]
        t["driver"], t["source"] = f"D{i}", f"D{i}.mat"
        frames.append(t)
    return pd.concat(frames, ignore_index=True)


@pytest.fixture
def repo(tmp_path):
    """A working copy of the repository (tracked and untracked, not ignored, files)."""
    work = copy_repository(tmp_path / "repo")
    params = yaml.safe_load((work / "params.yaml").read_text())
    params["data"]["dataset"] = "default"
    params["identify"]["n_starts"] = 2
    params["identify"]["groups"]["n_starts"] = 1   # per-driver fits start at the pooled one anyway
    (work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    sh(work, "git", "init", "-q")
    return work


def cli(cwd, *args):
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}", "PYTHONPATH": str(cwd)}
    return subprocess.run([sys.executable, "-m", "pipeline", "--quiet", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def sh(cwd, *cmd):
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}"}
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    """A small study up to the discrepancy table (two training runs), with its params.yaml."""
    from pipeline.stages import average, discrepancy, discretise, identify, ingest

    work = tmp_path_factory.mktemp("size")
    (work / "data_raw").mkdir()
    shutil.copy(REPO / "data_raw" / "default_drivers.mat", work / "data_raw")
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["data"]["dataset"] = "default"
    params["identify"].update(n_starts=1, max_nfev=20, groups={"n_starts": 1})
    (work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    here = os.getcwd()
    os.chdir(work)
    try:
        for stage in (ingest, average, identify, discretise, discrepancy):
            stage.main(params)
    finally:
        os.chdir(here)
    return work, params
