"""The tests' fixtures; what they share that is not a fixture is in helpers.py."""

import os
import shutil

import pytest
import yaml

from helpers import REPO, copy_repository, g1_path, sh


@pytest.fixture(scope="session")
def g1():
    path = g1_path()
    if path is None:
        pytest.skip("G1.mat not found (set G1_MAT, or place it at data_raw/G1.mat or ../shared/data/G1.mat)")
    return path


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
