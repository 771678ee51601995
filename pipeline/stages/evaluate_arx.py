"""Stage ``evaluate_arx``: open-loop ARX velocity RMSE per run -> reports/metrics/identify.json.

Both ARX sources (fitted and paper eq. 11) and the constant speed model (HV
velocity = leader velocity) are scored on every run; means are over test runs.
Each driver's own model (``identify``'s per-driver fits) is scored on that
driver's runs (in sample: they are the runs it was fitted to) next to the pooled
and the paper's models, and the parameter spread is drawn.
"""

import json

import numpy as np
import pandas as pd

from pipeline.common import config
from pipeline.report import figures as plots
from pipeline.common.atomic import Staged
from pipeline.hv.arx import ARX
from pipeline.hv.tf import HumanTF
from pipeline.common.scoring import rmse

MODELS = ("fitted", "paper")


def score(table, arx):
    """Per-run RMSE of each ARX model and of the constant speed model."""
    rows = {}
    for run_id, g in table.groupby("run_id", sort=True):
        u, y, ok = g.v_leader.to_numpy(), g.v_follower.to_numpy(), g.valid.to_numpy()
        row = {"split": g.split.iloc[0], "driver": g.driver.iloc[0], "scenario": g.scenario.iloc[0]}
        for name, model in arx.items():
            row[f"rmse_arx_{name}"] = rmse(model.simulate(u), y, ok)
        row["rmse_csm"] = rmse(u, y, ok)
        rows[run_id] = row
    return rows


def main(params):
    table = pd.read_parquet(config.RUNS)
    arx_data = json.loads(config.ARX_JSON.read_text())
    arx = {m: ARX.from_dict(arx_data[m]) for m in MODELS}
    per_run = score(table, arx)
    test = [r for r, v in per_run.items() if v["split"] == "test"]
    train = [r for r, v in per_run.items() if v["split"] == "train"]
    keys = [f"rmse_arx_{m}" for m in MODELS] + ["rmse_csm"]
    metrics = {
        "test_runs": test, "train_runs": train,
        "runs_not_named_in_split": json.loads(config.DATA_QUALITY.read_text())["unnamed_runs_in_train"],
        "per_run": per_run,
        **{f"{k}_test_mean": float(np.mean([per_run[r][k] for r in test])) if test else None for k in keys},
        **{f"{k}_train_mean": float(np.mean([per_run[r][k] for r in train])) if train else None for k in keys},
    }
    metrics["drivers"] = {}
    for driver, entry in arx_data.get("drivers", {}).items():
        models = {**arx, "own": ARX.from_dict(entry)}
        runs = [g for _, g in table[table.driver == driver].groupby("run_id", sort=True)]
        u = [g.v_leader.to_numpy() for g in runs]
        y, ok = np.concatenate([g.v_follower.to_numpy() for g in runs]), np.concatenate([g.valid.to_numpy() for g in runs])
        metrics["drivers"][driver] = {
            "tf": entry["tf"], "runs": [g.run_id.iloc[0] for g in runs],
            # over all the driver's samples, the identification objective
            **{f"rmse_arx_{m}": rmse(np.concatenate([model.simulate(x) for x in u]), y, ok) for m, model in models.items()}}
    with Staged() as out:
        if metrics["drivers"]:
            fig = plots.parameter_spread({d: v["tf"] for d, v in metrics["drivers"].items()},
                                         arx_data["fitted"]["tf"], arx_data["paper"]["tf"], HumanTF.NAMES)
            plots.save(fig, out.path(config.FIGURES / "arx" / "drivers.png"))
        for run_id in test:
            g = table[table.run_id == run_id]
            u = g.v_leader.to_numpy()
            fig = plots.velocity_traces(g.time.to_numpy(), g.v_follower.to_numpy(),
                                        {f"ARX ({m}), RMSE {per_run[run_id][f'rmse_arx_{m}']:.2f}": arx[m].simulate(u) for m in MODELS},
                                        title=f"{run_id}: measured vs open-loop ARX")
            plots.save(fig, out.path(config.FIGURES / "arx" / f"{run_id}.png"))
        out.json(config.IDENTIFY_METRICS, metrics)
    return metrics
