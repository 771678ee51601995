"""Stage ``ingest``: configured driver logs -> data_processed/runs.parquet + data-quality report."""

from pathlib import Path

from pipeline.common import config
from pipeline.common.atomic import Staged
from pipeline.data.tidy import load_runs, summarise_flags
from pipeline.common.errors import PipelineError
from pipeline.common.progress import progress


def check_sources_exist(ds):
    for spec in ds["sources"]:
        path = Path(spec["path"])
        if not path.exists():
            hint = (" (run `python -m pipeline fetch-paper-data [--from PATH]` to place the paper's data)"
                    if ds["name"] == "g1" else
                    " (run `python -m pipeline import-pairs PATH` to place a folder of car-following pairs; "
                    "docs/ngsim.md)" if spec.get("format") == "pairs" else "")
            raise PipelineError(f"{path}: file not found{hint}")


def main(params):
    ds = config.dataset(params)
    ing = config.section(params, "ingest")
    check_sources_exist(ds)
    table, flags, unnamed = load_runs(
        ds["sources"], dt=params["sample_time"], max_gap=ing["max_gap"], quality_params=ing["quality"],
        train=ds.get("train", []), test=ds.get("test", []), progress=lambda xs: progress(xs, desc="ingest", unit="run"),
    )
    per_run = {}
    counts = summarise_flags(flags)
    for run_id, g in table.groupby("run_id", sort=True):
        per_run[run_id] = {
            "driver": g.driver.iloc[0], "scenario": g.scenario.iloc[0], "source": g.source.iloc[0],
            "split": g.split.iloc[0], "samples": int(len(g)), "duration_s": round(float(g.time.iloc[-1]), 3),
            "invalid_samples": int((~g.valid).sum()), "flags": counts.get(run_id, {}),
        }
    report = {
        "dataset": ds["name"], "policy": ing["quality"]["policy"], "thresholds": {k: v for k, v in ing["quality"].items() if k != "policy"},
        "runs": per_run, "unnamed_runs_in_train": unnamed, "n_flags": len(flags), "flags": flags,
    }
    with Staged() as out:
        table.to_parquet(out.path(config.RUNS), index=False)
        out.json(config.DATA_QUALITY, report)
    return table, report
