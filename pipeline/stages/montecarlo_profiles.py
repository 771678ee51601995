"""Stage ``montecarlo_profiles``: controllers under other conventions, each beside today's ``montecarlo`` run.
"""

import json

from pipeline.common import config
from pipeline.common.atomic import Staged
from pipeline.montecarlo.collector import run_collect
from pipeline.montecarlo.outputs import calibration_table, summaries
from pipeline.montecarlo.settings import MonteCarlo
from pipeline.montecarlo.tasks import make_tasks


def main(params):
    """Stage ``montecarlo_profiles``: controllers under other conventions, each beside today's run.

    ``montecarlo.compare.like_for_like``: nominal and GP-MPC under that profile (one scenario and plant)
    beside the same controllers under ``mpc.profile`` (today's run, ``montecarlo.json``); does the GP-MPC
    still travel farther and keep a larger gap when both share one cost?  ``montecarlo.compare.tightening``:
    the GP-MPC with the standard-deviation tightening on one plant in every scenario, beside the variance
    form: its margin and P(step).  ``montecarlo.compare.prediction_start``: nominal and GP-MPC predicting
    from the measured HV velocities instead of their own ARX filter, on the listed plants in every scenario,
    with the accuracy of their predicted HV positions over the horizon.  ``montecarlo.compare.speed_limit``: the
    listed controllers and plants with another HV speed limit (``limit``, null: none) beside
    ``montecarlo.hv_speed_limit`` (today's run): what bounding the simulated human changes.
    """
    settings = MonteCarlo.from_params(params)
    cmp_, scenarios = settings.compare, settings.scenarios
    base = json.loads(config.MONTECARLO_METRICS.read_text())
    n = cmp_.rollouts
    lf, tg, ps = cmp_.like_for_like, cmp_.tightening_plant, cmp_.prediction_start
    tasks = [t for c in ("nominal", "gp") for t in make_tasks(settings, lf.scenario, lf.plant, c, n,
                                                              profile=lf.profile, label=f"{c}@{lf.profile}")]
    tasks += [t for scenario in scenarios
              for t in make_tasks(settings, scenario, tg, "gp", n, label="gp@std", tightening="std")]
    tasks += [t for scenario in scenarios for plant in ps.plants for c in ps.controllers
              for t in make_tasks(settings, scenario, plant, c, n, label=f"{c}@measured", calibrate=True,
                                  prediction_start="measured")]
    sl, limit = cmp_.speed_limit, cmp_.other_limit
    other = "unbounded" if limit is None else f"limit={limit:g}"
    tasks += [t for scenario in scenarios for plant in sl.plants for c in sl.controllers
              for t in make_tasks(settings, scenario, plant, c, n, label=f"{c}@{other}", hv_speed_limit=limit)]
    with Staged() as out:
        c = run_collect(tasks, out.path(config.MONTECARLO_PROFILES_ROWS), settings.closed_loop.steps, settings.workers,
                        settings.backend, desc="profiles", scheduler=settings.scheduler)
        res, cal = summaries(c.frame, settings), calibration_table(c.calibration)
        today = {k: base["results"][lf.scenario][lf.plant][k] for k in ("nominal", "gp")}
        shared = {k: res[lf.scenario][lf.plant][f"{k}@{lf.profile}"] for k in ("nominal", "gp")}

        def verdict(r):
            d = r["gp"]["distance_av1"]["value"] - r["nominal"]["distance_av1"]["value"]
            g = r["gp"]["min_gap_p5"]["value"] - r["nominal"]["min_gap_p5"]["value"]
            return {"distance_gp_minus_nominal": d, "min_gap_p5_gp_minus_nominal": g, "gp_farther": d > 0,
                    "gp_larger_gap": g > 0}

        start = {s: {p: {k: {"arx": base["results"][s][p][k], "measured": res[s][p][f"{k}@measured"],
                             "calibration_arx": base["calibration"]["per"].get(s, {}).get(p, {}).get(k),
                             "calibration_measured": cal.get(s, {}).get(p, {}).get(f"{k}@measured")}
                         for k in ps.controllers} for p in ps.plants} for s in scenarios}
        metrics = {"rollouts": n, "wall_seconds": c.seconds, "memory": c.memory,
                   "like_for_like": {"scenario": lf.scenario, "plant": lf.plant, "profile": lf.profile,
                                     "today": today, "shared_cost": shared,
                                     "gp_vs_nominal_today": verdict(today), "gp_vs_nominal_shared_cost": verdict(shared)},
                   "tightening": {"plant": tg, "p_def": settings.closed_loop.base.p_def,
                                  "scenarios": {s: {"variance": base["results"][s][tg]["gp"],
                                                    "std": res[s][tg]["gp@std"]} for s in scenarios}},
                   "prediction_start": {"plants": list(ps.plants), "controllers": list(ps.controllers), "results": start},
                   "speed_limit": {"plants": list(sl.plants), "controllers": list(sl.controllers),
                                   "limit": settings.section["hv_speed_limit"], "other": limit,
                                   "results": {s: {p: {k: {"limit": base["results"][s][p][k],
                                                           "other": res[s][p][f"{k}@{other}"]}
                                                       for k in sl.controllers} for p in sl.plants}
                                               for s in scenarios}}}
        out.json(config.MONTECARLO_PROFILES_METRICS, metrics)
    return metrics
