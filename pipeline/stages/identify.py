"""Stage ``identify``: fit eq. (1) to the averaged traces -> models/transfer_function.json."""

import numpy as np
import pandas as pd

from pipeline import config
from pipeline.atomic import write_json
from pipeline.errors import PipelineError
from pipeline.hv.identify import fit_tf, output_error
from pipeline.hv.tf import HumanTF


def select_traces(avg, subset, traces):
    """The averaged traces to fit: one per scenario, or the pooled one."""
    sub = avg[avg.subset == subset]
    if sub.empty:
        raise PipelineError(f"no averaged traces for subset {subset!r} (is any run in that split?)")
    if traces == "pooled":
        groups = ["pooled"]
    elif traces == "scenarios":
        groups = sorted(g for g in sub.group.unique() if g != "pooled")
    else:
        raise PipelineError(f"params.yaml: identify.traces = {traces!r}; use scenarios or pooled")
    out = []
    for g in groups:
        part = sub[sub.group == g]
        out.append((g, part.runs.iloc[0].split(","), part.v_leader.to_numpy(), part.v_follower.to_numpy()))
    return out


def main(params):
    p = config.section(params, "identify")
    dt = params["sample_time"]
    pade_order = config.section(params, "discretise", "pade_order")
    paper = HumanTF(**config.section(params, "discretise", "paper_tf"))
    avg = pd.read_parquet(config.AVERAGES)
    chosen = select_traces(avg, p["subset"], p["traces"])
    traces = [(u, y) for _, _, u, y in chosen]
    fit = fit_tf(traces, dt=dt, bounds=p["bounds"], initial=p["initial"], n_starts=p["n_starts"],
                 seed=params["seed"], pade_order=pade_order, max_nfev=p["max_nfev"])
    paper_res = output_error(paper, traces, dt, pade_order)
    result = {
        "equation": "G_H(s) = K (1 + Tz s) / (1 + 2 gamma Tw s + Tw^2 s^2) exp(-Td s)   [paper eq. 1]",
        "fitted": fit.tf.to_dict(),
        "paper_eq11": paper.to_dict(),
        "fit_rmse": fit.rmse,
        "paper_rmse_on_same_traces": float(np.sqrt(np.mean(np.concatenate(paper_res) ** 2))),
        "traces": [{"group": g, "runs": runs, "samples": int(len(u)), "rmse_fitted": r,
                    "rmse_paper": float(np.sqrt(np.mean(e**2)))}
                   for (g, runs, u, _), r, e in zip(chosen, fit.rmse_per_trace, paper_res)],
        "subset": p["subset"], "sample_time": dt, "pade_order": pade_order, "starts": fit.starts,
    }
    write_json(config.TF_JSON, result)
    return result
