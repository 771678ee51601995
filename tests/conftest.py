import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.io

REPO = Path(__file__).resolve().parents[1]
G1_SHA256 = "630db2e3f957435eee62c32b7dab35e97feb4faa3eb5f36b26904814da8fae96"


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
