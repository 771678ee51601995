"""What the Monte-Carlo stages write: per-configuration summaries, calibration tables, and MLflow children and views.

Shared by the ``montecarlo``, ``montecarlo_sweep`` and ``montecarlo_profiles`` stages, which
wire params to the rollouts (:mod:`pipeline.montecarlo.tasks`) and write these to files and MLflow.
"""

import json

import numpy as np

from pipeline.montecarlo import stats
from pipeline.montecarlo.plants import DRAWN
from pipeline.montecarlo.rollouts import summarise
from pipeline.study.artifacts import PLANTS
from pipeline.tracking import runs as mlruns
from pipeline.tracking import views as mlviews

ID_COLUMNS = ["scenario", "plant", "controller", "p_def", "rollout", "fold"]


EXPERIMENT = "closed-loop-montecarlo"


def child_metrics(summary):
    """One configuration's summary as flat MLflow metrics: ``name`` is the value, ``name_ci_low`` etc. the rest."""
    out = {}
    for k, v in summary.items():
        if k in ("p_def", "confidence"):
            continue
        if isinstance(v, dict):
            out.update({(k if sub == "value" else f"{k}_{sub}"): x for sub, x in v.items()})
        else:
            out[k] = v
    return mlruns.numeric(out)


def mc_view(key, name, search, group_by):
    cols = [mlviews.param_column(p) for p in ("scenario", "plant", "controller", "p_def")]
    cols += [mlviews.metric_column(m) for m in ("collision_rate", "p_step_gap_ok", "p_step_gap_ok_ci_low",
                                                 "p_step_gap_ok_ci_high", "min_gap_p5", "distance_av1", "rollouts")]
    return mlviews.View(key=key, name=name, columns=cols, search=search, group_by=group_by,
                         bar_charts=["p_step_gap_ok", "collision_rate", "min_gap_p5", "distance_av1"])


def children(results, stage, extra=None):
    """:class:`mlruns.Child` runs of ``{scenario: {plant: {label: summary}}}``."""
    out = []
    for scenario, ps in results.items():
        for plant, cs in ps.items():
            for label, m in cs.items():
                controller = label.split("@")[0]
                out.append(mlruns.Child(
                    run_name=f"{scenario}/{plant}/{label}",
                    params={"scenario": scenario, "plant": plant, "controller": controller, "label": label,
                            "p_def": m["p_def"], **(extra or {})},
                    metrics=child_metrics(m), tags={"stage": stage, "configuration": "true"}))
    return out


def summarise_group(g, mc):
    """:func:`summarise` of one configuration's rows (``mc``: MonteCarlo; AVs at the limit ``mpc.v``).

    A ``population`` (or ``car_following``) plant's summary adds ``over_drivers``: P(step) and the collision rate with intervals
    over the drivers drawn (:func:`pipeline.montecarlo.stats.cluster_estimate`), beside the ones over rollouts."""
    out = summarise(g.drop(columns=ID_COLUMNS), float(g.p_def.iloc[0]), mc.confidence, mc.bootstrap_resamples,
                    mc.seed, v_max=mc.closed_loop.base.v_max)
    if getattr(mc.plants.get(g.plant.iloc[0]), "model", None) in DRAWN:
        kw = dict(confidence=mc.confidence, resamples=mc.bootstrap_resamples, seed=mc.seed)
        out["over_drivers"] = {"p_step_gap_ok": stats.cluster_estimate(g.frac_steps_gap_ok, g.fold, **kw),
                               "collision_rate": stats.cluster_estimate(g.collision, g.fold, **kw),
                               "rollouts_per_driver": {str(d): int(n) for d, n in g.fold.value_counts().sort_index().items()}}
    return out


def summaries(frame, mc):
    """``{scenario: {plant: {controller: summary}}}`` of the rollout rows ``frame``."""
    out = {}
    for (scenario, plant, controller, _), g in frame.groupby(["scenario", "plant", "controller", "p_def"], sort=True):
        out.setdefault(scenario, {}).setdefault(plant, {})[controller] = summarise_group(g, mc)
    return out


def paired(frame, mc, treated="gp_ar1_gap", baseline="gp_ar1"):
    """``{scenario: {plant: comparison}}``: ``treated`` against ``baseline`` rollout by rollout, wherever both ran.

    The rollouts of one index meet the same driver and the same draws (common random numbers), so the difference of
    their shares of steps with gap >= Delta is a paired sample: its mean with a percentile-bootstrap interval over
    the rollouts (``difference``, ``treated - baseline``; an interval below zero: ``treated`` is the less safe), and
    the collisions of each.
    """
    out = {}
    kw = dict(confidence=mc.confidence, resamples=mc.bootstrap_resamples, seed=mc.seed)
    for (scenario, plant), g in frame.groupby(["scenario", "plant"], sort=True):
        a, b = g[g.controller == treated], g[g.controller == baseline]
        if a.empty or b.empty:
            continue
        both = a.merge(b, on="rollout", suffixes=("_t", "_b"))
        diff = stats.estimate(both.frac_steps_gap_ok_t - both.frac_steps_gap_ok_b, **kw)
        out.setdefault(scenario, {})[plant] = {
            "treated": treated, "baseline": baseline, "rollouts": int(len(both)), "difference": diff,
            "less_safe": bool(diff["ci_high"] < 0.0),
            "collisions": {treated: int(both.collision_t.sum()), baseline: int(both.collision_b.sum())}}
    return out


def plant_gp_accuracy(form):
    """The grid's measured interpolation error per plant model (``models/plants/summary.json``) under ``form``
    (``montecarlo.plant_gp``)."""
    if form.form != "grid":
        return {"form": form.form}
    grids = json.loads((PLANTS / "summary.json").read_text()).get("grids", {})
    return {"form": "grid", "spacing": form.spacing, "per_model": grids,
            "mean_max_abs": max((g["mean_max_abs"] for g in grids.values()), default=None),
            "var_max_abs": max((g["var_max_abs"] for g in grids.values()), default=None)}


def calibration_table(counts):
    """``{scenario: {plant: {controller: {n, coverage, exceedance, rmse}}}}`` of :attr:`Collected.calibration`."""
    out = {}
    for (scenario, plant, name, _), c in sorted(counts.items()):
        n = np.maximum(c[0], 1)
        out.setdefault(scenario, {}).setdefault(plant, {})[name] = {
            "n": c[0].astype(int).tolist(), "coverage": (c[1] / n).tolist(), "exceedance": (c[2] / n).tolist(),
            "rmse": np.sqrt(c[3] / n).tolist()}
    return out
