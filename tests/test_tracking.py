"""MLflow tracking through a real server, and no duplicate runs from DVC's run cache."""

import json
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
import yaml
from helpers import REPO

pytestmark = pytest.mark.slow
BIN = Path(sys.executable).parent


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def mlflow_server(tmp_path):
    port = free_port()
    store = tmp_path / "server"
    store.mkdir()
    proc = subprocess.Popen(
        [str(BIN / "mlflow"), "server", "--backend-store-uri", f"sqlite:///{store / 'mlflow.db'}",
         "--artifacts-destination", str(store / "artifacts"), "--host", "127.0.0.1", "--port", str(port),
         "--workers", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=store)
    url = f"http://127.0.0.1:{port}"
    deadline = time.time() + 90
    while True:
        try:
            with urllib.request.urlopen(f"{url}/health", timeout=2) as r:
                if r.status == 200:
                    break
        except OSError:
            pass
        if proc.poll() is not None or time.time() > deadline:
            proc.kill()
            pytest.fail("mlflow server did not start")
        time.sleep(0.5)
    yield url
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()


def tiny_params():
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["data"]["dataset"] = "default"
    params["data"]["datasets"]["default"]["train"] = ["logdata1_SA", "logdata2_SB"]
    params["data"]["datasets"]["default"]["test"] = ["logdata1_SC"]
    params["identify"]["n_starts"] = 1
    params["identify"]["max_nfev"] = 30
    params["identify"]["groups"]["n_starts"] = 1   # the per-driver fits upstream: not what these tests check
    params["gp"]["sparse"].update(num_inducing=10, iterations=20)
    params["gp"]["latency_repeats"] = 5
    params["gp"]["experiment"] = "test-experiment"
    return params


def test_train_gp_logs_to_a_real_mlflow_server(tmp_path, mlflow_server, monkeypatch):
    from mlflow.tracking import MlflowClient

    from pipeline.stages import (
        average,
        discrepancy,
        discretise,
        identify,
        ingest,
        train_gp,
    )

    work = tmp_path / "proj"
    (work / "data_raw").mkdir(parents=True)
    shutil.copy(REPO / "data_raw" / "default_drivers.mat", work / "data_raw")
    monkeypatch.chdir(work)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server)
    params = tiny_params()
    for stage in (ingest, average, identify, discretise, discrepancy):
        stage.main(params)
    metrics = train_gp.main(params, "sparse")

    client = MlflowClient(tracking_uri=mlflow_server)
    exp = client.get_experiment_by_name("test-experiment")
    runs = client.search_runs([exp.experiment_id])
    assert len(runs) == 1
    run = runs[0]
    assert run.info.status == "FINISHED"
    assert run.data.params["variant"] == "sparse"
    assert run.data.params["num_inducing"] == "10"
    assert run.data.params["arx_source"] == "paper"
    assert run.data.metrics["rmse_arx_gp_mean"] == pytest.approx(metrics["rmse_arx_gp_mean"])
    assert run.data.metrics["coverage_2sigma_mean"] == pytest.approx(metrics["coverage_2sigma_mean"])
    history = client.get_metric_history(run.info.run_id, "train_loss")
    assert len(history) == metrics["iterations"]
    assert run.data.tags["mlflow.source.git.commit"]
    names = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert "sparse.json" in names and "logdata1_SC.png" in names
    on_disk = json.loads(Path("reports/metrics/gp/sparse.json").read_text())
    assert on_disk["rmse_arx_gp_mean"] == pytest.approx(run.data.metrics["rmse_arx_gp_mean"])


def sh(cwd, *cmd, env=None):
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout + out.stderr


def test_run_cache_restore_creates_no_mlflow_run(tmp_path):
    from mlflow.tracking import MlflowClient

    work = tmp_path / "repo"
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        if (REPO / f).is_file():
            (work / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(REPO / f, work / f)
    params = tiny_params()
    params["data"]["dataset"] = "default"
    (work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}", "MLFLOW_TRACKING_URI": f"sqlite:///{tmp_path / 'ml.db'}"}
    sh(work, "git", "init", "-q")
    sh(work, "git", "add", "-A")
    sh(work, "git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")

    def n_runs():
        client = MlflowClient(tracking_uri=env["MLFLOW_TRACKING_URI"])
        exp = client.get_experiment_by_name("test-experiment")
        runs = client.search_runs([exp.experiment_id]) if exp else []
        assert all(r.info.status == "FINISHED" and r.data.metrics for r in runs), "an empty or unfinished run"
        return len(runs)

    sh(work, str(BIN / "dvc"), "repro", "-q", "train_gp@sparse", env=env)
    assert n_runs() == 1
    sh(work, str(BIN / "dvc"), "repro", "-q", "train_gp@sparse", env=env)  # nothing changed
    assert n_runs() == 1
    changed = yaml.safe_load((work / "params.yaml").read_text())
    changed["gp"]["sparse"]["iterations"] = 25
    (work / "params.yaml").write_text(yaml.safe_dump(changed, sort_keys=False))
    sh(work, str(BIN / "dvc"), "repro", "-q", "train_gp@sparse", env=env)
    assert n_runs() == 2
    first = json.loads((work / "reports/metrics/gp/sparse.json").read_text())
    (work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    log = sh(work, str(BIN / "dvc"), "repro", "train_gp@sparse", env=env)  # back: restored from the run cache
    assert "skipping run" in log or "is cached" in log, log
    assert n_runs() == 2
    assert json.loads((work / "reports/metrics/gp/sparse.json").read_text()) != first


def test_queued_experiment_workspace_logs_to_the_repository_store(tmp_path):
    from pipeline.tracking.store import repo_root

    repo = tmp_path / "project"
    queued = repo / ".dvc" / "tmp" / "exps" / "tmpab12cd"
    queued.mkdir(parents=True)
    assert repo_root(queued) == repo.resolve()
    assert repo_root(repo) == repo.resolve()
