"""A queued DVC experiment sweep: two values give two experiments and two MLflow runs that line up."""

import json
import os
import subprocess
import time

import pytest
import yaml
from helpers import BIN

DVC = str(BIN / "dvc")


def run(cwd, *cmd, timeout=900):
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}  # the default sqlite store
    env["PATH"] = f"{BIN}:{env['PATH']}"
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, " ".join(cmd) + "\n" + out.stdout + out.stderr
    return out.stdout


def experiments(show):
    """``{name: params}`` of every experiment in ``dvc exp show --json`` output."""
    found = {}

    def walk(node):
        if isinstance(node, dict):
            if node.get("name") and isinstance(node.get("data"), dict) and node["data"].get("params"):
                found[node["name"]] = node["data"]["params"]["params.yaml"]["data"]
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(show)
    return found


@pytest.mark.slow
def test_queued_sweep_gives_two_experiments_and_two_mlflow_runs(repo):  # noqa: F811
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["gp"]["sparse"]["iterations"] = 40
    params["identify"].update(n_starts=1, max_nfev=30)   # the shared upstream: its fit is not what this tests
    params["identify"]["groups"]["n_starts"] = 1
    params["data"]["datasets"]["default"].update(train=["logdata1_SA", "logdata2_SB"], test=["logdata1_SC"])
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    run(repo, DVC, "repro", "-q", "discrepancy")          # the shared upstream, once, into the cache
    run(repo, "git", "add", "-A")
    run(repo, "git", "-c", "user.name=ci", "-c", "user.email=ci@example.org", "commit", "-qm", "baseline")
    # the README's form: one command, comma-separated values -> one queued experiment per value
    run(repo, DVC, "exp", "run", "--queue", "train_gp@sparse", "-S", "gp.sparse.num_inducing=8,24")
    run(repo, DVC, "queue", "start", "-j", "2")
    deadline = time.time() + 900
    while True:
        status = run(repo, DVC, "queue", "status")
        if "Queued" not in status and "Running" not in status:
            break
        assert time.time() < deadline, status
        time.sleep(5)
    assert "Failed" not in status, status + run(repo, DVC, "queue", "logs", status.split()[-1])

    exps = {name: p for name, p in experiments(json.loads(run(repo, DVC, "exp", "show", "--json"))).items()
            if p.get("gp", {}).get("sparse", {}).get("num_inducing") in (8, 24)}
    assert sorted(p["gp"]["sparse"]["num_inducing"] for p in exps.values()) == [8, 24], exps

    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{repo / 'mlflow.db'}")   # the repository's store, not a copy's
    exp = client.get_experiment_by_name("hv-discrepancy")
    runs = client.search_runs([exp.experiment_id])
    by_name = {r.data.tags.get("dvc_experiment"): r for r in runs}
    assert set(by_name) == set(exps) and len(runs) == 2
    for name, r in by_name.items():
        assert int(r.data.params["num_inducing"]) == exps[name]["gp"]["sparse"]["num_inducing"]
    rmse = [r.data.metrics["rmse_arx_gp_mean"] for r in runs]
    assert rmse[0] != rmse[1]
