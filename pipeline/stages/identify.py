"""Stage ``identify``: fit eq. (1) -> models/transfer_function.json.

The *pooled* model is fitted to the averaged traces of ``identify.subset`` (the
model the later stages use by default).  Besides it, one model per driver, one
per dataset (source file) and, for each driver, one from every *other* driver's
runs (leave-one-driver-out, used by the Monte-Carlo mismatch plant) are fitted
jointly to the individual runs of the group, all splits (a driver's runs are
split across train and test, so the train runs alone would leave scenarios
out), with the first start at the pooled fit.

Every fit records ``at_bound`` (:func:`pipeline.hv.identify.at_bounds`: the
parameters that ended on a bound of ``identify.bounds``), and the stage prints
one warning line per such fit.
"""

import logging

import numpy as np
import pandas as pd

from pipeline import paper
from pipeline.common import config
from pipeline.common.atomic import write_json
from pipeline.common.errors import PipelineError
from pipeline.hv.identify import at_bounds, fit_tf, output_error
from pipeline.hv.tf import HumanTF
from pipeline.common.scoring import rms
from pipeline.common.pool import map_unordered
from pipeline.common.progress import progress
from pipeline.study.groups import run_groups

log = logging.getLogger(__name__)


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


def fit_one(job):
    """One group's fit of eq. (1) (a task of :func:`fit_groups`, run in this process or a worker)."""
    tr, pooled, paper, dt, p, seed, pade_order, n_starts = job
    # first start at the pooled fit, so a group's model is never worse than it on the group's runs
    f = fit_tf(tr, dt=dt, bounds=p["bounds"], initial=pooled.to_dict(), n_starts=n_starts,
               seed=seed, pade_order=pade_order, max_nfev=p["max_nfev"])
    return {"tf": f.tf.to_dict(), "at_bound": at_bounds(f.tf, p["bounds"]), "rmse": f.rmse,
            "rmse_paper": rms(np.concatenate(output_error(paper, tr, dt, pade_order))),
            "rmse_pooled": rms(np.concatenate(output_error(pooled, tr, dt, pade_order)))}


def fit_groups(runs, pooled, paper, dt, p, seed, pade_order, workers=1, backend="loky"):
    """Fit eq. (1) to each group of :func:`run_groups`; ``{kind: {name: fit}}``.

    ``p`` is the ``identify`` params section (bounds, ``max_nfev``, ``groups.n_starts``,
    ``groups.kfold_above``, ``groups.folds``, ``groups.kfold_starts``: the starts of a k-fold
    leave-out fit, which holds most of the data).  The fits are independent tasks on
    ``workers`` processes (:func:`pipeline.common.pool.map_unordered`); each is
    seeded by ``seed`` alone, so the result does not depend on workers or order.
    Leave-out fits are filed under every driver they leave out, with ``held_out``.
    """
    per_run = {r: (g.v_leader.to_numpy(), g.v_follower.to_numpy(), g.valid.to_numpy()) for r, g in runs.groupby("run_id")}
    g = p["groups"]
    groups, held = run_groups(runs, g.get("kfold_above"), g.get("folds", 10))
    todo = [(kind, name, ids) for kind, named in groups.items() for name, ids in named.items()]
    kfold = any(len(h) > 1 for h in held.values())
    # a k-fold leave-out fit holds most of the data, whose optimum is next to the pooled fit it starts from
    starts = {kind: g.get("kfold_starts", 1) if kfold and kind == "leave_one_driver_out" else g["n_starts"]
              for kind in groups}
    jobs = [([per_run[r] for r in ids], pooled, paper, dt, p, seed, pade_order, starts[kind]) for kind, _, ids in todo]
    fits = [None] * len(jobs)
    with progress(total=len(jobs), desc="identify per driver", unit="fit") as bar:
        for n, fit in map_unordered(fit_one, jobs, workers, backend):
            fits[n] = fit
            bar.update(1)
    out = {kind: {} for kind in groups}
    for (kind, name, ids), fit in zip(todo, fits):
        out[kind][name] = {"tf": fit["tf"], "at_bound": fit["at_bound"], "runs": ids,
                           **{k: v for k, v in fit.items() if k not in ("tf", "at_bound")}}
    lodo = out["leave_one_driver_out"]
    if kfold:
        out["leave_one_driver_out"] = {d: {**lodo["+".join(h)], "held_out": h} for d, h in held.items()}
    return out


def spread(fits):
    """Mean, standard deviation, min and max of each TF parameter over the per-driver fits."""
    out = {}
    for name in HumanTF.NAMES:
        x = np.array([f["tf"][name] for f in fits.values()])
        out[name] = {"mean": float(x.mean()), "std": float(x.std(ddof=1)) if len(x) > 1 else 0.0,
                     "min": float(x.min()), "max": float(x.max())}
    return out


def main(params):
    p = config.section(params, "identify")
    dt = params["sample_time"]
    pade_order = config.section(params, "discretise", "pade_order")
    eq11 = HumanTF(**paper.EQ11)
    initial = paper.EQ11 if p["initial"] == "paper" else p["initial"]
    avg = pd.read_parquet(config.AVERAGES)
    chosen = select_traces(avg, p["subset"], p["traces"])
    traces = [(u, y) for _, _, u, y in chosen]
    fit = fit_tf(traces, dt=dt, bounds=p["bounds"], initial=initial, n_starts=p["n_starts"],
                 seed=params["seed"], pade_order=pade_order, max_nfev=p["max_nfev"])
    paper_res = output_error(eq11, traces, dt, pade_order)
    result = {
        "equation": "G_H(s) = K (1 + Tz s) / (1 + 2 gamma Tw s + Tw^2 s^2) exp(-Td s)   [paper eq. 1]",
        "fitted": fit.tf.to_dict(),
        "fitted_at_bound": at_bounds(fit.tf, p["bounds"]),
        "bounds": {k: list(map(float, v)) for k, v in p["bounds"].items()},
        "paper_eq11": eq11.to_dict(),
        "fit_rmse": fit.rmse,
        "paper_rmse_on_same_traces": rms(np.concatenate(paper_res)),
        "traces": [{"group": g, "runs": runs, "samples": int(len(u)), "rmse_fitted": r, "rmse_paper": rms(e)}
                   for (g, runs, u, _), r, e in zip(chosen, fit.rmse_per_trace, paper_res)],
        "subset": p["subset"], "sample_time": dt, "pade_order": pade_order, "starts": fit.starts,
    }

    result.update(fit_groups(pd.read_parquet(config.RUNS), fit.tf, eq11, dt, p, params["seed"], pade_order,
                             workers=p.get("workers", 1), backend=p.get("backend", "loky")))
    result["driver_spread"] = spread(result["drivers"])
    write_json(config.TF_JSON, result)
    flagged = [(label, flags, values) for label, flags, values in
               [("pooled fit", result["fitted_at_bound"], result["fitted"])] +
               [(f"{kind} {name}", f["at_bound"], f["tf"]) for kind in ("drivers", "datasets", "leave_one_driver_out")
                for name, f in result[kind].items()] if flags]
    for label, flags, values in flagged[:5]:
        log.warning("identify: %s stopped on a bound: %s; widen identify.bounds in params.yaml and rerun "
                    "(docs/identification.md)", label,
                    ", ".join(f"{k} = {values[k]:.3f} on its {side} bound {p['bounds'][k]}" for k, side in flags.items()))
    if len(flagged) > 5:
        log.warning("identify: %d more fits stopped on a bound (`at_bound` in %s)", len(flagged) - 5, config.TF_JSON)
    return result
