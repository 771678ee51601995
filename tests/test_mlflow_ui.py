"""What a user sees in MLflow: GP runs with durations, source, datasets and a loadable model; the Monte-Carlo
configurations as child runs; the UI opened at the runs in a real browser.

The store is a small study made here with ``dvc repro train_gp plant_models`` on two training runs, or, when
``PIPELINE_UI_REPO`` names a repository (CI sets it after ``dvc repro`` on G1), that repository's store.
"""

import json
import os
import queue
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from html import unescape
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers import REPO, copy_repository

from pipeline.gp.portable import PortableGP

pytestmark = pytest.mark.slow
BIN = Path(sys.executable).parent
VARIANTS = ("exact", "sparse", "svgp")


def sh(cwd, *cmd, env=None):
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout


def small_params(params):
    params["data"]["dataset"] = "default"
    params["data"]["datasets"]["default"]["train"] = ["logdata1_SA", "logdata2_SB"]
    params["data"]["datasets"]["default"]["test"] = ["logdata1_SC"]
    params["identify"]["n_starts"] = 1
    params["identify"]["max_nfev"] = 30
    params["identify"]["groups"]["n_starts"] = 1
    params["gp_data"]["subsample"] = 20
    params["gp"]["exact"]["iterations"] = 8
    params["gp"]["sparse"].update(num_inducing=10, iterations=20)
    params["gp"]["svgp"].update(num_inducing=10, epochs=15)
    params["gp"]["latency_repeats"] = 5
    # the UI needs the GP runs: no gap plants to train, and a spacing fit (upstream of plant_models) kept small
    params["montecarlo"]["plants"] = {k: v for k, v in params["montecarlo"]["plants"].items()
                                      if v["model"] not in ("own_gap", "lodo_gap")}
    params["identify_spacing"].update(n_starts=1, max_nfev=30)
    params["identify_spacing"]["bootstrap"].update(resamples=2, drivers_up_to=0)
    return params


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """``(repository, tracking uri)`` holding the three GP variants' runs."""
    given = os.environ.get("PIPELINE_UI_REPO")
    if given:
        repo = Path(given).resolve()
        return repo, os.environ.get("MLFLOW_TRACKING_URI") or f"sqlite:///{repo / 'mlflow.db'}"
    work = tmp_path_factory.mktemp("ui") / "repo"
    copy_repository(work)
    params = small_params(yaml.safe_load((work / "params.yaml").read_text()))
    (work / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    uri = f"sqlite:///{work / 'mlflow.db'}"
    env = {**os.environ, "PATH": f"{BIN}:{os.environ['PATH']}", "MLFLOW_TRACKING_URI": uri}
    sh(work, "git", "init", "-q")
    sh(work, "git", "add", "-A")
    sh(work, "git", "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "study")
    sh(work, str(BIN / "dvc"), "repro", "-q", "train_gp", "plant_models", env=env)
    return work, uri


def client_of(uri):
    from mlflow.tracking import MlflowClient
    return MlflowClient(tracking_uri=uri)


def latest_runs(study):
    repo, uri = study
    client = client_of(uri)
    params = yaml.safe_load((repo / "params.yaml").read_text())
    exp = client.get_experiment_by_name(params["gp"]["experiment"])
    runs = {}
    for run in client.search_runs([exp.experiment_id], order_by=["attributes.start_time DESC"]):
        runs.setdefault(run.data.params["variant"], run)
    return exp, runs


def lock_md5(repo, path):
    lock = yaml.safe_load((repo / "dvc.lock").read_text())
    for stage in lock["stages"].values():
        for out in stage.get("outs", []):
            if out["path"] == path:
                return out["md5"]
    raise KeyError(path)


def test_gp_runs_carry_source_duration_and_the_dvc_datasets(study):
    repo, uri = study
    exp, runs = latest_runs(study)
    assert sorted(runs) == sorted(VARIANTS)
    assert exp.tags["mlflow.experimentKind"] == "custom_model_development"
    head = sh(repo, "git", "rev-parse", "HEAD").strip()
    md5 = {p: lock_md5(repo, p) for p in ("data_processed/discrepancy.parquet", "data_processed/runs.parquet")}
    for variant, run in runs.items():
        tags = run.data.tags
        assert tags["mlflow.source.git.commit"] == head
        assert tags["mlflow.source.name"] == "pipeline/stages/train_gp.py"
        assert tags["mlflow.source.type"] == "LOCAL"
        assert tags["mlflow.project.entryPoint"] == f"train_gp@{variant}"
        assert run.info.status == "FINISHED"
        on_disk = json.loads((repo / "reports/metrics/gp" / f"{variant}.json").read_text())
        assert run.info.end_time - run.info.start_time >= 1000 * on_disk["train_seconds"]
        inputs = {d.dataset.name: d for d in run.inputs.dataset_inputs}
        assert set(inputs) == {"discrepancy", "test-runs"}
        train, test = inputs["discrepancy"], inputs["test-runs"]
        assert train.dataset.digest == md5["data_processed/discrepancy.parquet"]
        assert test.dataset.digest == md5["data_processed/runs.parquet"]
        assert json.loads(train.dataset.source)["uri"].endswith("data_processed/discrepancy.parquet")
        assert {t.key: t.value for t in train.tags}["mlflow.data.context"] == "training"
        assert json.loads(train.dataset.profile)["num_rows"] == on_disk["n_train"]
        assert [o.model_id for o in run.outputs.model_outputs], "no model among the run's outputs"
    view = json.loads(exp.tags["mlflow.sharedViewState.gp-variants"])
    assert "metrics.`rmse_arx_gp_mean`" in json.loads(view["state"])["selectedColumns"]


@pytest.mark.parametrize("variant", VARIANTS)
def test_pyfunc_model_loaded_by_run_id_predicts_as_portable_gp(study, variant):
    import mlflow

    repo, uri = study
    _, runs = latest_runs(study)
    mlflow.set_tracking_uri(uri)
    model = mlflow.pyfunc.load_model(f"runs:/{runs[variant].info.run_id}/model")
    assert [c.name for c in model.metadata.get_input_schema().inputs] == ["vh_prev", "vl_prev"]
    rng = np.random.default_rng(3)
    frame = pd.DataFrame({"vh_prev": rng.uniform(0, 30, 64), "vl_prev": rng.uniform(0, 30, 64)})
    out = model.predict(frame)
    mean, var = PortableGP.load(repo / "models" / "gp" / variant).predict(frame.to_numpy())
    np.testing.assert_allclose(out["mean"].to_numpy(), mean, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out["variance"].to_numpy(), var, rtol=0, atol=1e-12)
    assert (out["variance"] >= 0).all()


def test_montecarlo_logs_one_child_run_per_configuration(study, tmp_path, monkeypatch):
    from pipeline.stages import montecarlo

    repo, _ = study
    for d in ("models", "reports"):
        shutil.copytree(repo / d, tmp_path / d, ignore=shutil.ignore_patterns("*.png", "rollouts*.parquet"))
    monkeypatch.chdir(tmp_path)
    uri = f"sqlite:///{tmp_path / 'mc.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    params = yaml.safe_load((repo / "params.yaml").read_text())
    mc = params["montecarlo"]
    mc.update(scenarios=["braking"], plants={k: mc["plants"][k] for k in ("own", "lodo")},
              controllers=["nominal", "gp"], rollouts=3, workers=1, calibration=False)
    params["mpc"]["duration"] = 8.0
    metrics = montecarlo.main(params)
    client = client_of(uri)
    exp = client.get_experiment_by_name(montecarlo.EXPERIMENT)
    runs = client.search_runs([exp.experiment_id])
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    kids = [r for r in runs if "mlflow.parentRunId" in r.data.tags]
    assert len(parents) == 1 and {k.data.tags["mlflow.parentRunId"] for k in kids} == {parents[0].info.run_id}
    assert len(kids) == 1 * 2 * 2
    names = None
    for kid in kids:
        p = kid.data.params
        expect = metrics["results"][p["scenario"]][p["plant"]][p["controller"]]
        m = kid.data.metrics
        assert m["p_step_gap_ok"] == pytest.approx(expect["p_step_gap_ok"]["value"], abs=0)
        assert m["p_step_gap_ok_ci_low"] == pytest.approx(expect["p_step_gap_ok"]["ci_low"], abs=0)
        assert m["collision_rate"] == pytest.approx(expect["collision_rate"]["value"], abs=0)
        assert m["min_gap_p5"] == pytest.approx(expect["min_gap_p5"]["value"], abs=0)
        assert m["distance_av1"] == pytest.approx(expect["distance_av1"]["value"], abs=0)
        names = names or set(m)
        assert set(m) == names, "children must share metric names"
    on_disk = json.loads(Path("reports/metrics/montecarlo.json").read_text())
    assert on_disk["results"] == json.loads(json.dumps(metrics["results"]))


def chromium():
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


def visible_text(html):
    html = re.sub(r"<(script|style)[^>]*>.*?</\1>", " ", html, flags=re.S)
    return unescape(re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html)))


def render(browser, url, tmp_path):
    out = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--window-size=1920,1080",
                          f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=30000", "--dump-dom", url],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-2000:]
    return visible_text(out.stdout)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def read_links(proc, timeout):
    """``{label: url}`` printed by ``python -m pipeline ui``, read (on a thread) until the GP compare link."""
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in iter(proc.stdout.readline, "")] + [lines.put(None)],
                     daemon=True).start()
    deadline = time.time() + timeout
    urls, label = {}, None
    while time.time() < deadline:
        try:
            line = lines.get(timeout=1.0)
        except queue.Empty:
            assert proc.poll() is None, f"pipeline ui exited with {proc.returncode}"
            continue
        assert line is not None, f"pipeline ui closed its output; links so far: {urls}"
        if line.startswith("  http"):
            urls[label] = line.strip()
            if "compared" in label:
                return urls
        else:
            label = line.strip()
    pytest.fail(f"no compare link within {timeout} s; links: {urls}")


def test_ui_command_lands_a_browser_on_the_gp_runs(study, tmp_path):
    browser = chromium()
    if browser is None:
        if os.environ.get("PIPELINE_REQUIRE_BROWSER"):
            pytest.fail("PIPELINE_REQUIRE_BROWSER is set but no chromium/chrome is on PATH")
        pytest.skip("no chromium/chrome on PATH (CI installs Debian's chromium; `apt-get install chromium`)")
    repo, uri = study
    port = free_port()
    env = {**os.environ, "MLFLOW_TRACKING_URI": uri, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "ui", "--port", str(port)], cwd=repo, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        urls = read_links(proc, timeout=180)
        view = next(u for k, u in urls.items() if "GP variants" in k and not k.endswith("as charts"))
        assert view.startswith(f"http://127.0.0.1:{port}/#/experiments/") and "/runs?viewStateShareKey=" in view
        text = render(browser, view, tmp_path)
        assert "Send your first trace" not in text
        for variant in VARIANTS:
            assert f"gp-{variant}" in text, text[:3000]
        for column in ("rmse_arx_gp_mean", "Duration", "Dataset", "Source", "Models", "discrepancy", "degenerate"):
            assert column in text, column
        charts = next(u for k, u in urls.items() if "GP variants" in k and k.endswith("as charts"))
        text = render(browser, charts, tmp_path)
        assert "GP variants: hold-out accuracy (3)" in text, text[:3000]   # the view's chart section, 3 runs
        assert "rmse_arx_gp_mean" in text or "rmse_arx_gp_me" in text
        compare = next(u for k, u in urls.items() if "compared" in k)
        text = render(browser, compare, tmp_path)
        assert "Comparing 3 Runs" in text, text[:3000]
        for variant in VARIANTS:
            assert f"gp-{variant}" in text
        assert "Duration:" in text and "rmse_arx_mean" in text
        # each run's fit verdict (pipeline/gp/health.py) and its score on other drivers, side by side
        health = [r.data.tags.get("gp_health") for r in latest_runs(study)[1].values()]
        assert all(health) and "gp_health" in text and all(h in text for h in set(health)), health
        assert "grouped_rmse" in text and "degenerate" in text
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
    deadline = time.time() + 15
    while time.time() < deadline and listening(port):   # `kill` of the command stops the server it started
        time.sleep(0.5)
    assert not listening(port), "the MLflow server outlived `python -m pipeline ui`"


def listening(port):
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0
