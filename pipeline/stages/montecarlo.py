"""Stages ``montecarlo`` and ``montecarlo_sweep``: safety measured over seeded stochastic rollouts.

``montecarlo``: for each scenario x plant x controller of the ``montecarlo``
params, ``rollouts`` closed loops against a stochastic HV, run in lockstep
chunks on the workers (:mod:`pipeline.distribute`); writes
``reports/metrics/montecarlo.json`` (metrics with 95% intervals, wall time,
rollouts per second, peak memory), ``reports/montecarlo/rollouts.parquet``
(one row per rollout, streamed), ``reports/montecarlo/gap_percentiles.npz``
(the 5/25/50/75/95 % gap per step and configuration) and the figures in
``reports/figures/montecarlo/``, and logs one MLflow parent run with one child
run per scenario x plant x controller (the same metric names in every child, so
the UI compares them as rows).

``montecarlo_sweep``: GP-MPC over ``sweep.p_def`` on one scenario and plant,
beside the nominal and CSM points of ``montecarlo``: the safety-efficiency
trade-off (``reports/metrics/montecarlo_sweep.json``, ``tradeoff.png``); one
MLflow parent run with a child per controller x p_def.

Plants (``montecarlo.plants``, :func:`pipeline.study.plant_folds`): ``own`` is
the controller's ARX with the ``mpc.plant_gp`` GP; ``fitted_tf`` and
``leave_one_driver_out`` come from ``plant_models``.  Under
``leave_one_driver_out`` rollout ``i`` is driver ``i mod n_drivers``, and every
controller gets that fold's models (the TF and GP of the other drivers; CSM
uses no HV model).
"""

import json
import time

import numpy as np
from scipy.stats import norm

from pipeline import config, plots, tracking
from pipeline.artifacts import PLANTS
from pipeline.atomic import Staged
from pipeline.distribute import PERCENTILES, make_tasks, run_collect
from pipeline.errors import PipelineError
from pipeline.gp import memory as size
from pipeline.mpc.montecarlo import summarise
from pipeline.study import plant_correlation

ID_COLUMNS = ["scenario", "plant", "controller", "p_def", "rollout", "fold"]
EXPERIMENT = "closed-loop-montecarlo"
SOURCE = "pipeline/stages/montecarlo.py"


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
    return tracking.numeric(out)


def mc_view(key, name, search, group_by):
    cols = [tracking.param_column(p) for p in ("scenario", "plant", "controller", "p_def")]
    cols += [tracking.metric_column(m) for m in ("collision_rate", "p_step_gap_ok", "p_step_gap_ok_ci_low",
                                                 "p_step_gap_ok_ci_high", "min_gap_p5", "distance_av1", "rollouts")]
    return tracking.View(key=key, name=name, columns=cols, search=search, group_by=group_by,
                         bar_charts=["p_step_gap_ok", "collision_rate", "min_gap_p5", "distance_av1"])


def children(results, stage, extra=None):
    """:class:`tracking.Child` runs of ``{scenario: {plant: {label: summary}}}``."""
    out = []
    for scenario, ps in results.items():
        for plant, cs in ps.items():
            for label, m in cs.items():
                controller = label.split("@")[0]
                out.append(tracking.Child(
                    run_name=f"{scenario}/{plant}/{label}",
                    params={"scenario": scenario, "plant": plant, "controller": controller, "label": label,
                            "p_def": m["p_def"], **(extra or {})},
                    metrics=child_metrics(m), tags={"stage": stage, "configuration": "true"}))
    return out


def summarise_group(g, mc, seed, v_max=None):
    """:func:`summarise` of one configuration's rows."""
    return summarise(g.drop(columns=ID_COLUMNS), float(g.p_def.iloc[0]), mc["confidence"], mc["bootstrap_resamples"],
                     seed, v_max=v_max)


def summaries(frame, mc, seed, v_max=None):
    out = {}
    for (scenario, plant, controller, _), g in frame.groupby(["scenario", "plant", "controller", "p_def"], sort=True):
        out.setdefault(scenario, {}).setdefault(plant, {})[controller] = summarise_group(g, mc, seed, v_max)
    return out


def steps_of(params):
    return int(round(config.section(params, "mpc", "duration") / params["sample_time"]))


def plant_gp_accuracy(params):
    """The grid's measured interpolation error per plant model (``models/plants/summary.json``)."""
    form = config.section(params, "montecarlo", "plant_gp")
    if form["form"] != "grid":
        return {"form": form["form"]}
    grids = json.loads((PLANTS / "summary.json").read_text()).get("grids", {})
    return {"form": "grid", "spacing": form["spacing"], "per_model": grids,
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


def budget(params):
    """``resources.memory_gb`` in bytes (a params error as a one-line :class:`PipelineError`)."""
    try:
        return size.budget_bytes(config.section(params, "resources", "memory_gb"))
    except ValueError as e:
        raise PipelineError(f"params.yaml: {e}") from None


def main(params):
    started = time.time()
    mc = config.section(params, "montecarlo")
    tasks = [t for scenario in mc["scenarios"] for plant in mc["plants"] for controller in mc["controllers"]
             for t in make_tasks(params, scenario, plant, controller, mc["rollouts"], calibrate=mc["calibration"])]
    rows_path = config.MONTECARLO / "rollouts.parquet"
    p_def = config.section(params, "mpc", "p_def")
    with Staged() as out:
        c = run_collect(tasks, out.path(rows_path), steps_of(params), mc["workers"], mc["backend"],
                        scheduler=mc.get("scheduler"), budget=budget(params))
        frame, pct, n = c.frame, c.percentiles, len(c.frame)
        v_max = config.section(params, "mpc", "v")[1]
        metrics = {"results": summaries(frame, mc, params["seed"], v_max), "rollouts_total": n, "wall_seconds": c.seconds,
                   "rollouts_per_second": n / c.seconds, "workers": mc["workers"], "backend": mc["backend"],
                   "chunk": mc["chunk"], "memory": c.memory, "plant_gp": plant_gp_accuracy(params),
                   "correlation": {p: plant_correlation(d) for p, d in mc["plants"].items()},
                   "hv_speed_limit": mc["hv_speed_limit"], "v_max": v_max,
                   "delta": config.section(params, "mpc", "delta"), "p_def": p_def,
                   "solver": config.section(params, "mpc", "solver", "name"), "controllers": list(mc["controllers"]),
                   "calibration": {"band": float(norm.ppf(p_def)), "per": calibration_table(c.calibration)},
                   "ci_method": "proportions: Clopper-Pearson; others: percentile bootstrap over rollouts"}
        fig_dir = config.FIGURES / "montecarlo"
        figures = []
        delta = metrics["delta"]
        t = np.arange(steps_of(params)) * params["sample_time"]
        with open(out.path(config.MONTECARLO / "gap_percentiles.npz"), "wb") as f:
            np.savez_compressed(f, percentiles=np.array(PERCENTILES),
                                **{"/".join(map(str, k)): v for k, v in sorted(pct.items())})
        for scenario in mc["scenarios"]:
            sub = frame[frame.scenario == scenario]
            path = fig_dir / f"min_gap_{scenario}.png"
            plots.save(plots.min_gap_histograms(sub, mc["plants"], mc["controllers"], delta,
                                                title=f"{scenario}: minimum HV-AV gap after the first "
                                                      f"{config.section(params, 'mpc', 'exclude_start')} s"),
                       out.path(path))
            figures.append(path)
            for plant in mc["plants"]:
                fans = {name: (pct[(scenario, plant, name, p_def)], metrics["results"][scenario][plant][name]["rollouts"])
                        for name in mc["controllers"]}
                path = fig_dir / f"gap_fan_{scenario}_{plant}.png"
                plots.save(plots.gap_fan(t, fans, delta, title=f"{scenario}, plant {plant}: HV-AV gap"), out.path(path))
                figures.append(path)
        gp_cal = {sc: {pl: {k: v for k, v in cs.items() if k.startswith("gp")} for pl, cs in ps.items()}
                  for sc, ps in metrics["calibration"]["per"].items()}
        if any(cs for ps in gp_cal.values() for cs in ps.values()):
            path = fig_dir / "calibration.png"
            plots.save(plots.calibration(gp_cal, p_def), out.path(path))
            figures.append(path)
        out.json(config.MONTECARLO_METRICS, metrics)
    tracking.log_run(experiment=EXPERIMENT, run_name="montecarlo",
                     params={**mc, "mpc.p_def": p_def, "dataset": config.section(params, "data", "dataset")},
                     metrics={"rollouts_total": n, "rollouts_per_second": metrics["rollouts_per_second"],
                              "wall_seconds": c.seconds, "main_maxrss_kb": c.memory.get("main_maxrss_kb")},
                     artifacts=[config.MONTECARLO_METRICS, *figures], tags={"stage": "montecarlo"},
                     source=SOURCE, entry_point="montecarlo", start_time=started,
                     children=children(metrics["results"], "montecarlo",
                                       {"rollouts_per_configuration": mc["rollouts"]}),
                     view=mc_view("configurations", "Monte Carlo: scenario x plant x controller, grouped by plant",
                                  "tags.stage = 'montecarlo' and tags.configuration = 'true'", "plant"))
    return metrics


def main_sweep(params):
    started = time.time()
    mc = config.section(params, "montecarlo")
    sw = mc["sweep"]
    scenario, plant = sw["scenario"], sw["plant"]
    main_metrics = json.loads(config.MONTECARLO_METRICS.read_text())["results"]
    try:
        others = {c: main_metrics[scenario][plant][c] for c in ("nominal", "csm") if c in mc["controllers"]}
    except KeyError:
        raise PipelineError(f"{config.MONTECARLO_METRICS}: no {scenario}/{plant} results; montecarlo.sweep must "
                            "name a scenario and plant of montecarlo.scenarios / montecarlo.plants") from None
    names = sw["controllers"]
    tasks = [t for name in names for p_def in sw["p_def"]
             for t in make_tasks(params, scenario, plant, name, sw["rollouts"], p_def)]
    path = config.FIGURES / "montecarlo_sweep" / "tradeoff.png"
    with Staged() as out:
        c = run_collect(tasks, out.path(config.MONTECARLO_SWEEP_ROWS), steps_of(params), mc["workers"], mc["backend"],
                        budget=budget(params),
                        desc="p_def sweep", scheduler=mc.get("scheduler"))
        v_max = config.section(params, "mpc", "v")[1]
        curves = {name: {f"{p_def:g}": summarise_group(g, mc, params["seed"], v_max)
                         for p_def, g in c.frame[c.frame.controller == name].groupby("p_def", sort=True)}
                  for name in names}
        metrics = {"scenario": scenario, "plant": plant, "rollouts": sw["rollouts"], "gp": curves.get("gp", {}),
                   "curves": curves, "others": others, "wall_seconds": c.seconds,
                   "rollouts_per_second": len(c.frame) / c.seconds, "memory": c.memory}
        plots.save(plots.tradeoff(curves, others, title=f"{scenario}, plant {plant}: p_def sweep"), out.path(path))
        out.json(config.MONTECARLO_SWEEP_METRICS, metrics)
    kids = [child for name, by_p in curves.items() for p_def, m in by_p.items()
            for child in children({scenario: {plant: {f"{name}@p_def={p_def}": m}}}, "montecarlo_sweep")]
    tracking.log_run(experiment=EXPERIMENT, run_name="montecarlo-sweep",
                     params={"sweep": sw, "dataset": config.section(params, "data", "dataset")},
                     metrics={"rollouts_total": len(c.frame), "rollouts_per_second": metrics["rollouts_per_second"],
                              "wall_seconds": c.seconds},
                     artifacts=[config.MONTECARLO_SWEEP_METRICS, path], tags={"stage": "montecarlo_sweep"},
                     source=SOURCE, entry_point="montecarlo_sweep", start_time=started, children=kids,
                     view=mc_view("sweep", "p_def sweep: one row per controller x p_def",
                                  "tags.stage = 'montecarlo_sweep' and tags.configuration = 'true'", "controller"))
    return metrics


def main_profiles(params):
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
    mc = config.section(params, "montecarlo")
    cmp_ = mc["compare"]
    base = json.loads(config.MONTECARLO_METRICS.read_text())
    n = cmp_["rollouts"]
    lf, tg, ps = cmp_["like_for_like"], cmp_["tightening"], cmp_["prediction_start"]
    tasks = [t for c in ("nominal", "gp") for t in make_tasks(params, lf["scenario"], lf["plant"], c, n,
                                                              profile=lf["profile"], label=f"{c}@{lf['profile']}")]
    tasks += [t for scenario in mc["scenarios"]
              for t in make_tasks(params, scenario, tg["plant"], "gp", n, label="gp@std", tightening="std")]
    tasks += [t for scenario in mc["scenarios"] for plant in ps["plants"] for c in ps["controllers"]
              for t in make_tasks(params, scenario, plant, c, n, label=f"{c}@measured", calibrate=True,
                                  prediction_start="measured")]
    sl = cmp_["speed_limit"]
    other = "unbounded" if sl["limit"] is None else f"limit={sl['limit']:g}"
    tasks += [t for scenario in mc["scenarios"] for plant in sl["plants"] for c in sl["controllers"]
              for t in make_tasks(params, scenario, plant, c, n, label=f"{c}@{other}", hv_speed_limit=sl["limit"])]
    with Staged() as out:
        c = run_collect(tasks, out.path(config.MONTECARLO_PROFILES_ROWS), steps_of(params), mc["workers"],
                        mc["backend"], desc="profiles", scheduler=mc.get("scheduler"))
        v_max = config.section(params, "mpc", "v")[1]
        res, cal = summaries(c.frame, mc, params["seed"], v_max), calibration_table(c.calibration)
        today = {k: base["results"][lf["scenario"]][lf["plant"]][k] for k in ("nominal", "gp")}
        shared = {k: res[lf["scenario"]][lf["plant"]][f"{k}@{lf['profile']}"] for k in ("nominal", "gp")}

        def verdict(r):
            d = r["gp"]["distance_av1"]["value"] - r["nominal"]["distance_av1"]["value"]
            g = r["gp"]["min_gap_p5"]["value"] - r["nominal"]["min_gap_p5"]["value"]
            return {"distance_gp_minus_nominal": d, "min_gap_p5_gp_minus_nominal": g, "gp_farther": d > 0,
                    "gp_larger_gap": g > 0}

        start = {s: {p: {k: {"arx": base["results"][s][p][k], "measured": res[s][p][f"{k}@measured"],
                             "calibration_arx": base["calibration"]["per"].get(s, {}).get(p, {}).get(k),
                             "calibration_measured": cal.get(s, {}).get(p, {}).get(f"{k}@measured")}
                         for k in ps["controllers"]} for p in ps["plants"]} for s in mc["scenarios"]}
        metrics = {"rollouts": n, "wall_seconds": c.seconds, "memory": c.memory,
                   "like_for_like": {"scenario": lf["scenario"], "plant": lf["plant"], "profile": lf["profile"],
                                     "today": today, "shared_cost": shared,
                                     "gp_vs_nominal_today": verdict(today), "gp_vs_nominal_shared_cost": verdict(shared)},
                   "tightening": {"plant": tg["plant"], "p_def": config.section(params, "mpc", "p_def"),
                                  "scenarios": {s: {"variance": base["results"][s][tg["plant"]]["gp"],
                                                    "std": res[s][tg["plant"]]["gp@std"]} for s in mc["scenarios"]}},
                   "prediction_start": {"plants": ps["plants"], "controllers": ps["controllers"], "results": start},
                   "speed_limit": {"plants": sl["plants"], "controllers": sl["controllers"],
                                   "limit": mc["hv_speed_limit"], "other": sl["limit"],
                                   "results": {s: {p: {k: {"limit": base["results"][s][p][k],
                                                           "other": res[s][p][f"{k}@{other}"]}
                                                       for k in sl["controllers"]} for p in sl["plants"]}
                                               for s in mc["scenarios"]}}}
        out.json(config.MONTECARLO_PROFILES_METRICS, metrics)
    return metrics
