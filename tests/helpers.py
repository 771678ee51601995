"""What the tests share that is not a fixture: paths, small models, simulated tables, and the CLI in or out of process.

Test modules import it (``from helpers import ...``; pytest puts tests/ on the path); the fixtures built on
it are in conftest.py, which pytest injects by name.  No test module imports another.
"""

import contextlib
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import scipy.io

from pipeline import paper
from pipeline.data.quality import resample
from pipeline.gp.portable import PortableGP
from pipeline.hv.simulator import G1_LIKE_PROFILES, DriverModel, simulate_run
from pipeline.hv.tf import HumanTF

REPO = Path(__file__).resolve().parents[1]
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


def cli(cwd, *args):
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}", "PYTHONPATH": str(cwd)}
    return subprocess.run([sys.executable, "-m", "pipeline", "--quiet", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def sh(cwd, *cmd):
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}"}
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout


def run_cli(cwd, *args):
    """``python -m pipeline --quiet ARGS`` in ``cwd``, in this process: exit code, stdout, stderr."""
    from pipeline import cli
    from pipeline.common import progress

    out, err, enabled, here = io.StringIO(), io.StringIO(), progress.ENABLED, os.getcwd()
    try:
        os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = cli.main(["--quiet", *args])
            except SystemExit as e:          # argparse
                code = e.code
            except Exception:                # a traceback would have reached the user
                import traceback
                traceback.print_exc()
                code = 1
    finally:
        os.chdir(here)
        progress.ENABLED = enabled
    return SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())


#: the two set-point profiles of the controller tests: steady 20 m/s, and braking to 10 m/s at t = 15 s
SCENARIOS = {"constant": [[0.0, 20.0]], "braking": [[0.0, 20.0], [15.0, 10.0]]}


def rngs(indices, seed=0):
    """One generator per rollout index, seeded as the Monte Carlo seeds its rollouts."""
    return [np.random.default_rng(np.random.SeedSequence([seed, 7, i])) for i in indices]


#: the residual-aware GP-MPC (``mpc.variants.gp_ar1``): more SQP iterations, line searches that halve
GP_AR1 = {"residual_rho": 0.9, "residual_measured": True, "deviation_noise": True}

#: G1.mat's quality settings and the paper's hold-out split (Sec. 2.4: in each scenario one driver's run is held out)
G1_QUALITY = {"policy": "keep", "speed_min": 0.0, "speed_max": 70.0, "accel_max": 15.0}
G1_TRAIN = ["logdata1_YN", "logdata1_ZH", "logdata2_ZH", "logdata2_RZ", "logdata3_ZH", "logdata3_RZ"]
G1_TEST = ["logdata1_RZ", "logdata2_YN", "logdata3_YN"]
