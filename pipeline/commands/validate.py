"""Command ``validate``: check driver-log files as ingest will read them; one summary line per run."""

from pipeline.common import config
from pipeline.data import quality
from pipeline.data.readers import read_source
from pipeline.data.tidy import summarise_flags
from pipeline.common.errors import DataError


def main(paths, params=None, driver=None, scenario=None, columns=None, units="m/s"):
    """Print one line per run of ``paths`` (or its problem); 1 when any file or run has a problem, else 0."""
    q = config.section(params, "ingest", "quality") if params else {
        "policy": "keep", "speed_min": 0.0, "speed_max": 70.0, "accel_max": 15.0}
    max_gap = config.section(params, "ingest", "max_gap") if params else 1.0
    failed, seen = False, {}
    for path in paths:
        spec = {"path": path, "driver": driver, "scenario": scenario, "columns": columns, "units": units}
        try:
            runs = read_source(spec)
        except DataError as exc:
            print(exc)
            failed = True
            continue
        for run in runs:
            try:
                if run.run_id in seen:
                    raise DataError(path, f"run id also defined in {seen[run.run_id]}", run=run.run_id)
                seen[run.run_id] = path
                quality.check_structure(run, max_gap=max_gap)
                flags = quality.find_flags(run, q["speed_min"], q["speed_max"], q["accel_max"])
                quality.apply_policy(run, flags, q["policy"])
            except DataError as exc:
                print(exc)
                failed = True
                continue
            t = run.frame["time"].to_numpy()
            rate = (len(t) - 1) / (t[-1] - t[0])
            counts = summarise_flags(flags).get(run.run_id, {})
            flag_text = ", ".join(f"{k} {n}" for k, n in counts.items()) or "none"
            print(f"{path}: {run.run_id}: driver {run.driver}, scenario {run.scenario}, "
                  f"{t[-1] - t[0]:.1f} s, {rate:.1f} Hz, {len(t)} samples; flags: {flag_text}")
    return 1 if failed else 0
