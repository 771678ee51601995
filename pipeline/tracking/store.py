"""The MLflow store of this repository: where it is, its experiments and the source tags of a run.

The store is ``sqlite:///<repository>/mlflow.db`` unless ``MLFLOW_TRACKING_URI`` is set
(e.g. ``http://127.0.0.1:5000`` for a shared ``mlflow server``).  Experiments are tagged as classic
model training (``mlflow.experimentKind = custom_model_development``).
"""

import os
import subprocess
from pathlib import Path

DEFAULT_DB = "mlflow.db"


EXPERIMENT_KIND = ("mlflow.experimentKind", "custom_model_development")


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


def _git(*args):
    try:
        out = subprocess.run(["git", *args], capture_output=True, text=True, timeout=10, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


def git_commit():
    return _git("rev-parse", "HEAD") or "unknown"


def source_tags(source, entry_point):
    """MLflow's standard source tags for a stage script run from this checkout."""
    tags = {"mlflow.source.name": source, "mlflow.source.type": "LOCAL", "mlflow.project.entryPoint": entry_point,
            "mlflow.source.git.commit": git_commit()}
    branch, url = _git("rev-parse", "--abbrev-ref", "HEAD"), _git("config", "--get", "remote.origin.url")
    if branch and branch != "HEAD":
        tags["mlflow.source.git.branch"] = branch
    if url:
        tags["mlflow.source.git.repoURL"] = url
    dirty = _git("status", "--porcelain", "--untracked-files=no", "--", "pipeline", "pyproject.toml")
    if dirty is not None:   # the code, not dvc.lock or outputs (which every repro changes)
        tags["code_changed_since_commit"] = str(bool(dirty)).lower()
    user = os.environ.get("USER") or os.environ.get("LOGNAME")
    if user:
        tags["mlflow.user"] = user
    return tags


def ensure_experiment(client, experiment, uri):
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        location = (repo_root() / "mlartifacts").resolve().as_uri() if uri.startswith("sqlite:") else None
        return client.create_experiment(experiment, artifact_location=location, tags=dict([EXPERIMENT_KIND]))
    if exp.tags.get(EXPERIMENT_KIND[0]) != EXPERIMENT_KIND[1]:
        client.set_experiment_tag(exp.experiment_id, *EXPERIMENT_KIND)
    return exp.experiment_id
