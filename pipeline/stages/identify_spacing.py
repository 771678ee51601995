"""Stage ``identify_spacing``: does the human answer to the gap? -> models/spacing.json.

Fits eq. (1) with the spacing response of :mod:`pipeline.hv.spacing` (pooled,
per driver, per dataset, leave-one-driver-out and each driver's own train runs,
:mod:`pipeline.study.spacing`), with bootstrap intervals, and scores every model
in free run (velocity and gap RMSE) on each run against the velocity-only ARX of
eq. (11) and of ``identify``'s fitted TF.  Runs without positions are left out
with one warning line per dataset, recorded under ``velocity_only``.
"""

import json
import logging

import pandas as pd

from pipeline import paper
from pipeline.common import config
from pipeline.common.atomic import Staged
from pipeline.common.errors import PipelineError
from pipeline.hv.identify_spacing import GapTrace, free_runs
from pipeline.hv.spacing import HumanModel
from pipeline.hv.tf import HumanTF
from pipeline.report import figures as plots
from pipeline.study.spacing import SpacingSettings, fit_all, held_out_scores, summary, with_positions

log = logging.getLogger(__name__)

EQUATION = ("v_H = G_H(s) v_L + k_g exp(-Td s) / (1 + 2 gamma Tw s + Tw^2 s^2) (gap - g0 - h v_H), "
            "G_H of eq. (1); K fixed at 1 (the steady state matches the speed ahead at the gap g0 + h v)")


def figure(runs, fits, s, velocity_only, out):
    """The free-run gap on the first test run: measured, the velocity-only models, the spacing models."""
    test = sorted(r for r, sp in fits["split"].items() if sp == "test") or sorted(fits["split"])
    r = test[0]
    g = runs[runs.run_id == r]
    tr = [GapTrace.from_frame(g)]
    names = {"eq11": "eq. (11)", "fitted_tf": "fitted TF"}
    models = {f"{names.get(name, name)}, velocity only": HumanModel(tf) for name, tf in velocity_only.items()}
    d = fits["driver"][r]
    models["spacing, pooled"] = HumanModel.from_dict(fits["pooled"]["model"], s.form)
    if d in fits["held_out"]:
        models[f"spacing, {d}'s train runs"] = HumanModel.from_dict(fits["held_out"][d]["model"], s.form)
    gaps = {label: free_runs(m, tr, s.dt, s.pade_order)[0][1] for label, m in models.items()}
    fig = plots.velocity_traces(g.time.to_numpy(), (g.p_leader - g.p_follower).to_numpy(), gaps,
                                title=f"{r}: free-run gap to the vehicle ahead", ylabel="gap [m]",
                                measured_label="measured gap")
    plots.save(fig, out.path(config.SPACING_FIGURE))
    return r


def main(params):
    s = SpacingSettings.from_params(params)
    runs_all = pd.read_parquet(config.RUNS)
    runs, velocity_only_sets = with_positions(runs_all)
    for name, why in velocity_only_sets.items():
        log.warning("identify_spacing: %s: %s; its runs keep the velocity-only model (eq. 1)", name, why)
    tf = json.loads(config.TF_JSON.read_text())
    velocity_only = {"eq11": HumanTF(**paper.EQ11), "fitted_tf": HumanTF(**tf["fitted"])}
    result = {"equation": EQUATION, "form": s.form, "fixed": s.fixed, "gap_weight": s.gap_weight,
              "bounds": {k: list(v) for k, v in s.bounds.items()}, "subset": s.subset,
              "velocity_only": velocity_only_sets}
    if runs.empty:
        metrics = {"velocity_only": velocity_only_sets, "fitted": False}
        with Staged() as out:
            out.json(config.SPACING_JSON, {**result, "fitted": False})
            out.json(config.SPACING_METRICS, metrics)
        return metrics
    try:
        fits = fit_all(runs, s)
    except ValueError as e:
        raise PipelineError(f"identify_spacing: {e}") from None
    per_run = held_out_scores(runs, fits, velocity_only, s)
    result.update(fits, fitted=True, scores=per_run)
    metrics = {
        "fitted": True, "velocity_only": velocity_only_sets,
        "pooled": {"model": fits["pooled"]["model"], "interval": fits["pooled"]["interval"], "interval_level": s.level,
                   "resamples": fits["pooled"]["resamples"], "at_bound": fits["pooled"]["at_bound"],
                   "runs": len(fits["pooled"]["runs"])},
        "k_g_interval_above_zero": bool(fits["pooled"]["interval"]["k_g"][0] > 0.0),
        "drivers": {d: {"k_g": f["model"]["k_g"], "g0": f["model"]["g0"], "h": f["model"]["h"],
                        "interval": {n: f["interval"][n] for n in ("k_g", "g0", "h")} if "interval" in f else None,
                        "runs": len(f["runs"]), "distinct_resamples": f.get("distinct_resamples")}
                    for d, f in fits["drivers"].items()},
        "test": summary(per_run, "test"), "train": summary(per_run, "train"),
    }
    flagged = [(label, f["at_bound"], f["model"]) for label, f in
               [("pooled fit", fits["pooled"])] + [(f"{kind} {name}", f) for kind in ("drivers", "datasets", "held_out")
                                                   for name, f in fits[kind].items()] if f["at_bound"]]
    for label, flags, values in flagged[:3]:
        log.warning("identify_spacing: %s stopped on a bound: %s (identify_spacing.bounds)", label,
                    ", ".join(f"{k} = {values[k]:.3f} ({side})" for k, side in flags.items()))
    if len(flagged) > 3:
        log.warning("identify_spacing: %d more fits stopped on a bound (`at_bound` in %s)", len(flagged) - 3,
                    config.SPACING_JSON)
    with Staged() as out:
        metrics["figure_run"] = figure(runs, fits, s, velocity_only, out)
        out.json(config.SPACING_JSON, result)
        out.json(config.SPACING_METRICS, metrics)
    return metrics
