"""The human models on car-following pairs: each calibrated pooled on the train runs, free-run on the test runs.

The protocol of :mod:`pipeline.hv.pairs`: every model gets one parameter vector from the train pairs by the same
seeded differential evolution, and every test pair is simulated open loop behind its recorded leader from its
recorded state, at the data's sample time.  The models:

* the toolkit's human, eq. (1) with the spacing response (:mod:`pipeline.hv.spacing`, ``lag`` form, ``K = 1``),
  with the standstill gap anchored in part on the pair's initial state (``anchor``,
  :func:`pipeline.hv.pairs.anchored_g0`), and the same without the anchor (issue 22's form);
* eq. (1), velocity only, and eq. (11) as printed (not calibrated);
* IDM, Gipps and OVM (:mod:`pipeline.hv.carfollowing`), once per calibration objective.

Each calibration is one task of :func:`pipeline.common.pool.map_unordered`; a task's result depends on its
inputs and the seed alone, so the numbers do not depend on the number of workers.
"""

import warnings
from functools import partial

import numpy as np

from pipeline import paper
from pipeline.common.pool import map_unordered
from pipeline.hv import carfollowing as cf
from pipeline.hv.identify import at_bounds
from pipeline.hv.pairs import (
    calibrate,
    human_free_run,
    scores,
    summary,
)
from pipeline.hv.tf import HumanTF
from pipeline.study.car_following.settings import (
    HUMAN_NAMES,
    TF_NAMES,
    human_of,
    names_of,
    vector,
)


def simulate(kind, x, batch, dt, pade_order):
    """The free runs ``(gap, speed)`` of model ``kind`` (``human``, ``eq1`` or a :data:`cf.MODELS` name) at ``x``."""
    if kind in cf.MODELS:
        m = cf.from_array(cf.MODELS[kind], x)
        return cf.free_run(m, batch.v_leader, batch.p_leader, batch.x0, batch.v0, batch.lengths, dt)
    model, anchor = human_of(x, names_of(kind))
    with warnings.catch_warnings():   # scipy flags the zero leading numerator coefficient (Tz = 0)
        warnings.simplefilter("ignore")
        return human_free_run(model, batch, dt, anchor=anchor, pade_order=pade_order)


def jobs(s):
    """Every calibration: ``(label, kind, names, bounds, objective, aggregate)``."""
    out = []
    human = [s.human_bounds[n] for n in HUMAN_NAMES]
    out.append(("spacing_model", "human", HUMAN_NAMES, human, s.human_objective, s.human_aggregate))
    plain = human[:-1] + [(0.0, 0.0)]
    out.append(("spacing_model_unanchored", "human", HUMAN_NAMES, plain, s.human_objective, s.human_aggregate))
    out.append(("eq1_velocity_only", "eq1", TF_NAMES, [s.tf_bounds[n] for n in TF_NAMES], s.human_objective,
                s.human_aggregate))
    for m in s.comparison:
        cls = cf.MODELS[m]
        for obj in s.objectives:
            out.append((f"{m}_{obj}", m, cf.names(cls), [cls.BOUNDS[n] for n in cf.names(cls)], obj,
                        s.comparison_aggregate))
    return out


def calibrate_task(item):
    label, kind, names, bounds, objective, aggregate, batch, s = item
    x, value, nfev = calibrate(partial(simulate, kind, dt=s.dt, pade_order=s.pade_order), bounds, batch,
                               objective=objective, aggregate=aggregate, seed=s.seed, maxiter=s.maxiter,
                               popsize=s.popsize)
    parameters = dict(zip(names, (float(v) for v in x)))
    free = [n for n, (lo, hi) in zip(names, bounds) if lo < hi]
    return {"kind": kind, "objective": objective, "aggregate": aggregate, "value": value, "evaluations": nfev,
            "parameters": parameters, "at_bound": at_bounds(parameters, dict(zip(names, bounds)), 0.0, free)}


def calibrate_all(train, s, progress=None):
    """``{label: calibration}`` of every model of :func:`jobs` on the train pairs."""
    js = jobs(s)
    items = [j + (train, s) for j in js]
    it = map_unordered(calibrate_task, items, s.workers, s.backend)
    out = {}
    for n, r in (progress(it, total=len(items)) if progress else it):
        out[js[n][0]] = r
    return {j[0]: out[j[0]] for j in js}


def score_all(fits, batch, s):
    """Per model: its per-pair scores on ``batch`` and their summary; eq. (11) as printed beside the fits."""
    out = {}
    for label, fit in fits.items():
        gap, speed = simulate(fit["kind"], vector(fit), batch, s.dt, s.pade_order)
        rows = scores(gap, speed, batch)
        out[label] = {"summary": summary(rows), "pairs": rows}
    eq11 = HumanTF(**paper.EQ11)
    gap, speed = simulate("eq1", eq11.as_array(), batch, s.dt, s.pade_order)
    rows = scores(gap, speed, batch)
    out["eq11"] = {"summary": summary(rows), "pairs": rows}
    return out


def protocol_check(published, batch, s):
    """The published parameters simulated by the toolkit's own models, on the pairs of ``batch``.

    ``published`` is ``{model: {"theta": {objective: {...}}, "per_pair": {objective: {pair: spacing_rmse}}}}``
    (:func:`pipeline.data.pairs.read_published`).  For each model and objective: the toolkit's mean spacing RMSE
    and the published one over the same pairs, and their relative difference.
    """
    out = {}
    for m, pub in published.items():
        if m not in cf.MODELS:
            continue
        for obj, theta in pub["theta"].items():
            per_pair = pub["per_pair"].get(obj, {})
            if not all(n in per_pair for n in batch.names):
                continue
            model = cf.MODELS[m](**{k: float(v) for k, v in theta.items()})
            gap, speed = cf.free_run(model, batch.v_leader, batch.p_leader, batch.x0, batch.v0, batch.lengths, s.dt)
            ours = summary(scores(gap, speed, batch))["spacing_rmse_mean"]
            theirs = float(np.mean([per_pair[n] for n in batch.names]))
            out[f"{m}_{obj}"] = {"toolkit": ours, "published": theirs, "relative": ours / theirs - 1.0,
                                 "within": bool(abs(ours / theirs - 1.0) <= s.protocol_tolerance)}
    return out
