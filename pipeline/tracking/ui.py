"""``python -m pipeline ui``: the MLflow UI on this repository's store, opened at the runs.

MLflow 3 opens an experiment on its GenAI pages unless the URL names the
training runs; the printed links go straight to the Runs table of each
experiment with its saved view (columns, sort order, charts; written by the
stages, see :class:`pipeline.tracking.views.View`) and to a compare view of the
latest run of each GP variant.
"""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

from pipeline.common.errors import PipelineError
from pipeline.common.signals import held_stops
from pipeline.gp.variants import VARIANTS as GP_VARIANTS
from pipeline.tracking import views as mlviews
from pipeline.tracking import store as mlstore


def runs_url(base, experiment_id, view=None):
    url = f"{base}/#/experiments/{experiment_id}/runs"
    return f"{url}?viewStateShareKey={urllib.parse.quote(view)}" if view else url


def compare_url(base, run_ids, experiment_ids):
    runs = urllib.parse.quote(json.dumps(list(run_ids), separators=(",", ":")))
    experiments = urllib.parse.quote(json.dumps(sorted(set(experiment_ids)), separators=(",", ":")))
    return f"{base}/#/compare-runs?runs={runs}&experiments={experiments}"


def links(uri, base, gp_experiment):
    """``[(label, url)]``: each experiment's runs (with its saved view) and the GP variants compared."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    out = []
    experiments = [e for e in client.search_experiments() if e.name != "Default"]
    experiments.sort(key=lambda e: (e.name != gp_experiment, e.name))
    for exp in experiments:
        views = sorted(k[len(mlviews.VIEW_TAG_PREFIX):] for k in exp.tags if k.startswith(mlviews.VIEW_TAG_PREFIX))
        if not views:
            out.append((f"{exp.name}: runs", runs_url(base, exp.experiment_id)))
        for v in views:
            name = json.loads(exp.tags[mlviews.VIEW_TAG_PREFIX + v]).get("name", v)
            url = runs_url(base, exp.experiment_id, v)
            out += [(f"{exp.name}: {name}", url), (f"{exp.name}: {name}, as charts", f"{url}&compareRunsMode=CHART")]
        if exp.name == gp_experiment:
            latest = {}
            for run in client.search_runs([exp.experiment_id], "attributes.status = 'FINISHED'",
                                          order_by=["attributes.start_time DESC"], max_results=500):
                latest.setdefault(run.data.params.get("variant"), run)
            ids = [latest[v].info.run_id for v in GP_VARIANTS if v in latest]
            if ids:
                names = ", ".join(v for v in GP_VARIANTS if v in latest)
                out.append((f"{exp.name}: latest {names} compared", compare_url(base, ids, [exp.experiment_id])))
    return out


def wait_healthy(url, proc, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if proc.poll() is not None:
            raise PipelineError(f"mlflow ui exited with code {proc.returncode} before it answered at {url}")
        try:
            with urllib.request.urlopen(f"{url}/health", timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            time.sleep(0.5)
    raise PipelineError(f"mlflow ui did not answer at {url} within {timeout} s")


def main(gp_experiment, host="127.0.0.1", port=5000, print_only=False):
    """Start ``mlflow ui`` on the repository's store (or use ``MLFLOW_TRACKING_URI``'s server) and print the links."""
    uri = mlstore.tracking_uri()
    remote = uri.startswith(("http://", "https://"))
    base = uri.rstrip("/") if remote else f"http://{host}:{port}"
    if print_only or remote:
        for label, url in links(uri, base, gp_experiment) or [("no runs yet (run `dvc repro`)", base)]:
            print(f"{label}\n  {url}", flush=True)
        return 0
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).exists():
        raise PipelineError(f"{uri[len('sqlite:///'):]}: no MLflow store yet; `dvc repro` (or any train_gp) creates it")
    cmd = [sys.executable, "-m", "mlflow", "ui", "--backend-store-uri", uri, "--host", host, "--port", str(port),
           "--workers", "1"]
    # its own process group: mlflow ui starts a uvicorn server and a job runner, stopped together below
    proc = None
    try:   # Ctrl-C, or `kill` (pipeline.cli.Terminated): the server is stopped too, not only this process
        with held_stops():   # Ctrl-C or a kill while the server is started is delivered once its PID is known
            proc = subprocess.Popen(cmd, start_new_session=True)
        found = links(uri, base, gp_experiment)   # while the server starts
        wait_healthy(base, proc)
        print(f"MLflow UI on {uri} (Ctrl-C stops it)", flush=True)
        for label, url in found or [("no runs yet (run `dvc repro`)", base)]:
            print(f"{label}\n  {url}", flush=True)
        return proc.wait()
    except KeyboardInterrupt:
        return 130
    finally:
        if proc is not None:
            _stop(proc)


def _stop(proc, timeout=20):
    """Stop the server's whole process group (SIGTERM, then SIGKILL), also when its first process has ended."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:   # every process of the group has ended
        return
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
