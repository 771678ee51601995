"""MLflow tracking: one run per trained model variant.

The store is ``sqlite:///<repository>/mlflow.db`` unless ``MLFLOW_TRACKING_URI``
is set (e.g. ``http://127.0.0.1:5000`` for a shared ``mlflow server``).  A run
is opened only once training and evaluation have succeeded, and everything is
logged in a few batched calls, so a failed stage leaves no empty run and a
stage restored from DVC's run cache (which executes nothing) adds none.

With the sqlite file, writers on one machine (parallel ``dvc queue`` workers)
take turns through a file lock beside the database (``mlflow.db.lock``), so two
stages finishing at once cannot both create the schema or hit "database is
locked".  Several machines need a shared ``mlflow server`` instead.
"""

import contextlib
import logging
import os
import subprocess
import time
from pathlib import Path

DEFAULT_DB = "mlflow.db"


def repo_root(cwd=None):
    """The repository the stage belongs to (DVC runs stages from the root).

    A queued ``dvc exp run`` executes in a temporary copy under
    ``<repo>/.dvc/tmp/exps/``; its runs belong to ``<repo>``'s store, not the copy's.
    """
    cwd = Path(cwd or Path.cwd()).resolve()
    parts = cwd.parts
    for i in range(len(parts) - 2):
        if parts[i] == ".dvc" and parts[i + 1] == "tmp" and parts[i + 2] == "exps":
            return Path(*parts[:i])
    return cwd


def tracking_uri():
    uri = os.environ.get("MLFLOW_TRACKING_URI")
    return uri if uri else f"sqlite:///{(repo_root() / DEFAULT_DB).resolve()}"


def git_commit():
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, f"{key}."))
        else:
            out[key] = v
    return out


def log_run(experiment, run_name, params, metrics, series=None, artifacts=(), tags=None):
    """Create one finished MLflow run holding everything at once; return its run id.

    Parameters
    ----------
    experiment : str
    run_name : str
    params : dict
        Nested dicts are flattened with dots; values are stringified by MLflow.
    metrics : dict
        Flat or nested numeric values; ``None`` values are skipped.
    series : dict, optional
        ``{name: [values]}`` logged as step series (e.g. the loss per iteration).
    artifacts : iterable of Path
        Files to attach (figures, the metrics JSON).
    tags : dict, optional
    """
    for name in ("alembic", "mlflow"):
        logging.getLogger(name).setLevel(logging.WARNING)

    uri = tracking_uri()
    lock = contextlib.nullcontext()
    if uri.startswith("sqlite:///"):
        from filelock import FileLock
        lock = FileLock(uri[len("sqlite:///"):] + ".lock", timeout=600)
    with lock:
        return _log(uri, experiment, run_name, params, metrics, series, artifacts, tags)


def _log(uri, experiment, run_name, params, metrics, series, artifacts, tags):
    from mlflow.entities import Metric, Param
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        location = None
        if uri.startswith("sqlite:"):
            location = (repo_root() / "mlartifacts").resolve().as_uri()
        exp_id = client.create_experiment(experiment, artifact_location=location)
    else:
        exp_id = exp.experiment_id
    all_tags = {"mlflow.runName": run_name, "git_commit": git_commit(), **(tags or {})}
    exp_name = os.environ.get("DVC_EXP_NAME")
    if exp_name:
        all_tags["dvc_experiment"] = exp_name
    run = client.create_run(exp_id, run_name=run_name, tags=all_tags)
    rid = run.info.run_id
    try:
        now = int(time.time() * 1000)
        flat_p = [Param(k, str(v)[:6000]) for k, v in _flatten(params).items()]
        flat_m = [Metric(k, float(v), now, 0) for k, v in _flatten(metrics).items()
                  if isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None]
        steps = [Metric(name, float(v), now, i) for name, values in (series or {}).items() for i, v in enumerate(values)]
        for chunk in range(0, len(flat_p), 100):
            client.log_batch(rid, params=flat_p[chunk:chunk + 100])
        ms = flat_m + steps
        for chunk in range(0, len(ms), 1000):
            client.log_batch(rid, metrics=ms[chunk:chunk + 1000])
        for path in artifacts:
            client.log_artifact(rid, str(path))
        client.set_terminated(rid, "FINISHED")
    except BaseException:
        client.set_terminated(rid, "FAILED")
        raise
    return rid
