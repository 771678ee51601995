"""Stage ``ingest``: configured driver logs -> data_processed/runs.parquet + data-quality report."""

from pathlib import Path

import numpy as np

from pipeline.common import config
from pipeline.common.atomic import Staged
from pipeline.data.tidy import load_runs, summarise_flags
from pipeline.common.errors import PipelineError
from pipeline.common.progress import progress
from pipeline.data.quality import standing


def check_sources_exist(ds):
    for spec in ds["sources"]:
        path = Path(spec["path"])
        if not path.exists():
            hint = (" (run `python -m pipeline fetch-paper-data [--from PATH]` to place the paper's data)"
                    if ds["name"] == "g1" else
                    " (run `python -m pipeline import-pairs PATH` to place a folder of car-following pairs; "
                    "docs/ngsim.md)" if spec.get("format") == "pairs" else "")
            raise PipelineError(f"{path}: file not found{hint}")


def set_summary(per_run):
    """The data-quality figures over every run: frame gaps, standing periods, the largest follower acceleration."""
    runs = per_run.values()
    return {"runs": len(per_run),
            "runs_with_frame_gaps": sum(r["clock"]["frame_gaps"] > 0 for r in runs),
            "frame_gaps": sum(r["clock"]["frame_gaps"] for r in runs),
            "step_max": max(r["clock"]["step_max"] for r in runs),
            "runs_standing": sum(r["standing"]["periods"] > 0 for r in runs),
            "standing_seconds": round(sum(r["standing"]["seconds"] for r in runs), 3),
            "accel_abs_max": max(r["accel_abs_max"] for r in runs)}


def main(params):
    ds = config.dataset(params)
    ing = config.section(params, "ingest")
    check_sources_exist(ds)
    table, flags, unnamed, clocks = load_runs(
        ds["sources"], dt=params["sample_time"], max_gap=ing["max_gap"], quality_params=ing["quality"],
        train=ds.get("train", []), test=ds.get("test", []), progress=lambda xs: progress(xs, desc="ingest", unit="run"),
        with_clocks=True,
    )
    per_run = {}
    counts = summarise_flags(flags)
    for run_id, g in table.groupby("run_id", sort=True):
        per_run[run_id] = {
            "driver": g.driver.iloc[0], "scenario": g.scenario.iloc[0], "source": g.source.iloc[0],
            "split": g.split.iloc[0], "samples": int(len(g)), "duration_s": round(float(g.time.iloc[-1]), 3),
            "invalid_samples": int((~g.valid).sum()), "flags": counts.get(run_id, {}),
            "clock": clocks[run_id], "standing": standing(g.time.to_numpy(), g.v_follower.to_numpy()),
            "accel_abs_max": round(float(np.max(np.abs(np.diff(g.v_follower.to_numpy()) / params["sample_time"]))), 3),
        }
    report = {
        "set": set_summary(per_run),
        "dataset": ds["name"], "policy": ing["quality"]["policy"], "thresholds": {k: v for k, v in ing["quality"].items() if k != "policy"},
        "runs": per_run, "unnamed_runs_in_train": unnamed, "n_flags": len(flags), "flags": flags,
    }
    with Staged() as out:
        table.to_parquet(out.path(config.RUNS), index=False)
        out.json(config.DATA_QUALITY, report)
    return table, report
