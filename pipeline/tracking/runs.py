"""MLflow runs: one run per trained model variant, one parent run per study, logged in a few batched calls.

The store is ``sqlite:///<repository>/mlflow.db`` unless ``MLFLOW_TRACKING_URI``
is set (e.g. ``http://127.0.0.1:5000`` for a shared ``mlflow server``).  A run
is opened only once training and evaluation have succeeded, with the stage's
real start time (so its duration spans the training), and everything is logged
in a few batched calls; if logging itself fails the run is deleted, so a failed
stage leaves no empty run, and a stage restored from DVC's run cache (which
executes nothing) adds none.

Each run carries MLflow's own source tags (``mlflow.source.git.commit``,
``mlflow.source.name``, ``mlflow.source.type``, the entry point in
``mlflow.project.entryPoint``), the DVC experiment name when ``dvc exp run``
runs it, its dataset inputs (:class:`Dataset`: the DVC-tracked file's md5 as the
digest, its path as the source) and optionally a pyfunc model (:class:`Model`).
Experiments are tagged as classic model training
(``mlflow.experimentKind = custom_model_development``) and can carry a saved
Runs view (:class:`View`).

With the sqlite file, writers on one machine (parallel ``dvc queue`` workers)
take turns through a file lock beside the database (``mlflow.db.lock``), so two
stages finishing at once cannot both create the schema or hit "database is
locked".  Several machines need a shared ``mlflow server`` instead.
"""

import contextlib
import logging
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.tracking.store import (
    ensure_experiment,
    source_tags,
    tracking_uri,
)


@dataclass
class Dataset:
    """A dataset input: ``frame`` (what the run used) read from the DVC-tracked ``path``."""

    path: Path
    name: str
    context: str
    frame: object
    targets: str = None


@dataclass
class Model:
    """A pyfunc model from code: ``code`` is the file that calls ``mlflow.models.set_model``."""

    code: Path
    artifacts: dict
    signature: object
    input_example: object
    name: str = "model"
    pip_requirements: list = field(default_factory=list)


@dataclass
class Child:
    """A nested run under the parent (``mlflow.parentRunId``) with its own params and metrics."""

    run_name: str
    params: dict
    metrics: dict
    tags: dict = field(default_factory=dict)










def _flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, f"{key}."))
        else:
            out[key] = v
    return out


def numeric(metrics):
    """Flattened numeric metrics (bools as 0/1; ``None`` and strings dropped)."""
    out = {}
    for k, v in _flatten(metrics).items():
        if isinstance(v, bool):
            out[k] = float(v)
        elif isinstance(v, (int, float)) and v is not None:
            out[k] = float(v)
    return out


def log_run(experiment, run_name, params, metrics, series=None, artifacts=(), tags=None, *, source, entry_point,
            start_time=None, datasets=(), model=None, children=(), view=None):
    """Create one finished MLflow run holding everything; return its run id.

    Parameters
    ----------
    experiment : str
    run_name : str
    params : dict
        Nested dicts are flattened with dots; values are stringified by MLflow.
    metrics : dict
        Flat or nested numeric values; ``None`` and string values are skipped.
    series : dict, optional
        ``{name: [values]}`` logged as step series (e.g. the loss per iteration).
    artifacts : iterable of Path
        Files to attach (figures, the metrics JSON).
    tags : dict, optional
    source, entry_point : str
        The stage script (``mlflow.source.name``) and the DVC stage (``mlflow.project.entryPoint``).
    start_time : float, optional
        Epoch seconds when the stage began (default: now); the run ends when logging ends.
    datasets : iterable of Dataset
    model : Model, optional
    children : iterable of Child
        Nested runs, each with the parent's start time.
    view : View, optional
        Saved Runs view written to the experiment (replacing one with the same key).
    """
    for name in ("alembic", "mlflow"):
        logging.getLogger(name).setLevel(logging.WARNING)
    uri = tracking_uri()
    lock = contextlib.nullcontext()
    if uri.startswith("sqlite:///"):
        from filelock import FileLock
        lock = FileLock(uri[len("sqlite:///"):] + ".lock", timeout=600)
    all_tags = {"mlflow.runName": run_name, **source_tags(source, entry_point), **(tags or {})}
    exp_name = os.environ.get("DVC_EXP_NAME")
    if exp_name:
        all_tags["dvc_experiment"] = exp_name
    start_ms = int(1000 * (start_time if start_time is not None else time.time()))
    with lock, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _log(uri, experiment, run_name, params, metrics, series, artifacts, all_tags, start_ms, datasets,
                    model, children, view)




def _batch(client, rid, params, metrics, series, now):
    from mlflow.entities import Metric, Param

    flat_p = [Param(k, str(v)[:6000]) for k, v in _flatten(params).items()]
    flat_m = [Metric(k, v, now, 0) for k, v in numeric(metrics).items()]
    steps = [Metric(name, float(v), now, i) for name, values in (series or {}).items() for i, v in enumerate(values)]
    for chunk in range(0, len(flat_p), 100):
        client.log_batch(rid, params=flat_p[chunk:chunk + 100])
    ms = flat_m + steps
    for chunk in range(0, len(ms), 1000):
        client.log_batch(rid, metrics=ms[chunk:chunk + 1000])


def _log(uri, experiment, run_name, params, metrics, series, artifacts, tags, start_ms, datasets, model, children,
         view):
    import mlflow
    from mlflow.entities import DatasetInput, InputTag
    from mlflow.tracking import MlflowClient

    from pipeline.common.atomic import file_digest

    client = MlflowClient(tracking_uri=uri)
    exp_id = ensure_experiment(client, experiment, uri)
    run = client.create_run(exp_id, start_time=start_ms, run_name=run_name, tags=tags)
    rid = run.info.run_id
    made = [rid]
    try:
        now = int(time.time() * 1000)
        _batch(client, rid, params, metrics, series, now)
        inputs = []
        for d in datasets:
            ds = mlflow.data.from_pandas(d.frame, source=str(d.path), name=d.name, targets=d.targets,
                                         digest=file_digest(d.path, "md5"))
            inputs.append(DatasetInput(ds._to_mlflow_entity(), tags=[InputTag("mlflow.data.context", d.context)]))
        if inputs:
            client.log_inputs(rid, datasets=inputs)
        for path in artifacts:
            client.log_artifact(rid, str(path))
        for child in children:
            child_tags = {"mlflow.runName": child.run_name, "mlflow.parentRunId": rid,
                          **{k: v for k, v in tags.items() if k.startswith("mlflow.source") or k == "dvc_experiment"},
                          **child.tags}
            c = client.create_run(exp_id, start_time=start_ms, run_name=child.run_name, tags=child_tags)
            made.append(c.info.run_id)
            _batch(client, c.info.run_id, child.params, child.metrics, None, now)
            client.set_terminated(c.info.run_id, "FINISHED")
        if model is not None:
            mlflow.set_tracking_uri(uri)
            with mlflow.start_run(run_id=rid):
                mlflow.pyfunc.log_model(name=model.name, python_model=str(model.code),
                                        artifacts={k: str(v) for k, v in model.artifacts.items()},
                                        signature=model.signature, input_example=model.input_example,
                                        pip_requirements=model.pip_requirements)
        client.set_terminated(rid, "FINISHED")
        if view is not None:
            client.set_experiment_tag(exp_id, *view.tag(int(time.time() * 1000)))
    except BaseException:
        for r in made:
            with contextlib.suppress(Exception):
                client.delete_run(r)
        raise
    return rid
