"""Stage ``mpc_metrics``: the closed-loop runs gathered beside the paper's Tables 1-3."""

import json

from pipeline.common import config
from pipeline.common.atomic import write_json
from pipeline.common.errors import PipelineError
from pipeline.paper import TABLES as PAPER


def main(params):
    p = config.section(params, "mpc")
    runs, table = {}, []
    for scenario in p["run_scenarios"]:
        for controller in p["controllers"]:
            path = config.MPC_RUNS / f"{scenario}_{controller}.json"
            if not path.exists():
                raise PipelineError(f"{path}: missing; run `dvc repro mpc` first")
            m = json.loads(path.read_text())
            runs[f"{scenario}/{controller}"] = m
            row = {"scenario": scenario, "controller": controller,
                   "ours": m["final_position_av"] + [m["final_position_hv"], m["min_gap_hv_av_after_5s"]]}
            ref = PAPER.get(scenario, {}).get(controller)
            if ref is not None:
                row["paper"] = ref
                row["difference"] = [round(a - b, 3) for a, b in zip(row["ours"], ref)] if len(row["ours"]) == len(ref) else None
            table.append(row)
    out = {"runs": runs, "table_columns": ["AV final positions ...", "HV final position", "min HV-AV gap after 5 s"],
           "table": table}
    write_json(config.MPC_METRICS, out)
    return out
