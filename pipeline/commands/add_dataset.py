"""Command ``add-dataset``: validate a driver log, copy it into data_raw/, record it in the manifest.

The file is copied unchanged to ``data_raw/<file name>`` and its metadata
(driver, scenario, split, column mapping, units) appended to
``data_raw/manifest.yaml`` under the selected dataset; the ingest stage reads
the manifest on top of params.yaml, and ``data_raw/`` is a dependency of it,
so the next ``dvc repro`` takes the new driver through every stage.  A file
that fails validation is refused with nothing written.
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

from pipeline.common import config
from pipeline.common.atomic import atomic_path, file_digest, write_text
from pipeline.data.tidy import process_run, read_all
from pipeline.common.errors import PipelineError

HEADER = ("# Driver logs added with `python -m pipeline add-dataset`; the ingest stage reads these\n"
          "# entries on top of the sources in params.yaml. Edit or remove entries by hand if needed.\n")


def main(params, path, driver, scenario=None, split=None, columns=None, units="m/s"):
    """Validate, copy and record one log; return ``(target, run ids, stages dvc will rerun)``."""
    src = Path(path)
    if split not in (None, "train", "test"):
        raise PipelineError(f"--split must be train or test, not {split!r}")
    ds = config.dataset(params)
    target = Path("data_raw") / src.name
    spec = {"path": target.as_posix(), "driver": driver}
    if scenario is not None:
        spec["scenario"] = str(scenario)
    if columns:
        spec["columns"] = columns
    if units != "m/s":
        spec["units"] = units
    if split:
        spec["split"] = split
    # validate the file where it is, exactly as ingest will read it
    ing = config.section(params, "ingest")
    new_runs = read_all([{**spec, "path": str(src)}])
    for run in new_runs:  # MAT runs take driver and scenario from their variable names
        process_run(run, params["sample_time"], ing["max_gap"], ing["quality"])
    existing = {r.run_id for r in read_all([s for s in ds["sources"] if Path(s["path"]).exists()])}
    clash = sorted(existing & {r.run_id for r in new_runs})
    if clash:
        raise PipelineError(f"{src}: run id(s) {', '.join(clash)} already in dataset {ds['name']!r}")
    if any(Path(s["path"]) == target for s in ds["sources"]):
        raise PipelineError(f"{target}: already a source of dataset {ds['name']!r}")
    if target.exists() and file_digest(target) != file_digest(src):
        raise PipelineError(f"{target}: a different file with this name is already in data_raw/; rename it")

    manifest = config.load_manifest()
    manifest.setdefault(ds["name"], []).append(spec)
    if not target.exists():
        with atomic_path(target) as tmp:
            shutil.copyfile(src, tmp)
    write_text(config.MANIFEST, HEADER + yaml.safe_dump({"datasets": manifest}, sort_keys=False))
    return target, [r.run_id for r in new_runs], stages_to_rerun()


def stages_to_rerun():
    """Stage names ``dvc status`` reports as changed, or the reason DVC could not tell (a string).

    DVC is run from this interpreter's environment, so the answer does not depend
    on whether the virtual environment is on ``PATH``.
    """
    try:
        out = subprocess.run([sys.executable, "-m", "dvc", "status", "--json"], capture_output=True, text=True,
                             timeout=120)
    except (OSError, subprocess.SubprocessError) as e:
        return f"could not run dvc ({e})"
    if out.returncode != 0:
        lines = [ln for ln in (out.stderr or out.stdout).splitlines() if ln.strip()]
        return f"dvc status failed ({lines[0].strip() if lines else 'no message'})"
    try:
        return sorted(json.loads(out.stdout or "{}"))
    except ValueError:
        return "dvc status printed no JSON"
