"""Stages ``montecarlo`` and ``montecarlo_sweep``: safety measured over seeded stochastic rollouts.

``montecarlo``: for each scenario x plant x controller of the ``montecarlo``
params, ``rollouts`` closed loops against a stochastic HV, run in lockstep
chunks on the workers (:mod:`pipeline.distribute`); writes
``reports/metrics/montecarlo.json`` (metrics with 95% intervals, wall time,
rollouts per second, peak memory), ``reports/montecarlo/rollouts.parquet``
(one row per rollout, streamed), ``reports/montecarlo/gap_percentiles.npz``
(the 5/25/50/75/95 % gap per step and configuration) and the figures in
``reports/figures/montecarlo/``, and logs one MLflow run.

``montecarlo_sweep``: GP-MPC over ``sweep.p_def`` on one scenario and plant,
beside the nominal and CSM points of ``montecarlo``: the safety-efficiency
trade-off (``reports/metrics/montecarlo_sweep.json``, ``tradeoff.png``).

Plants (``montecarlo.plants``, :func:`pipeline.study.plant_folds`): ``own`` is
the controller's ARX with the ``mpc.plant_gp`` GP; ``fitted_tf`` and
``leave_one_driver_out`` come from ``plant_models``.  Under
``leave_one_driver_out`` rollout ``i`` is driver ``i mod n_drivers``, and every
controller gets that fold's models (the TF and GP of the other drivers; CSM
uses no HV model).
"""

import json

import numpy as np

from pipeline import config, plots, tracking
from pipeline.artifacts import PLANTS
from pipeline.atomic import Staged
from pipeline.distribute import PERCENTILES, make_tasks, run_collect
from pipeline.errors import PipelineError
from pipeline.mpc.montecarlo import summarise
from pipeline.study import plant_correlation

ID_COLUMNS = ["scenario", "plant", "controller", "p_def", "rollout", "fold"]


def summarise_group(g, mc, seed):
    """:func:`summarise` of one configuration's rows."""
    return summarise(g.drop(columns=ID_COLUMNS), float(g.p_def.iloc[0]), mc["confidence"], mc["bootstrap_resamples"],
                     seed)


def summaries(frame, mc, seed):
    out = {}
    for (scenario, plant, controller, _), g in frame.groupby(["scenario", "plant", "controller", "p_def"], sort=True):
        out.setdefault(scenario, {}).setdefault(plant, {})[controller] = summarise_group(g, mc, seed)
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


def main(params):
    mc = config.section(params, "montecarlo")
    tasks = [t for scenario in mc["scenarios"] for plant in mc["plants"] for controller in mc["controllers"]
             for t in make_tasks(params, scenario, plant, controller, mc["rollouts"])]
    rows_path = config.MONTECARLO / "rollouts.parquet"
    with Staged() as out:
        frame, pct, seconds, memory = run_collect(tasks, out.path(rows_path), steps_of(params), mc["workers"],
                                                  mc["backend"], scheduler=mc.get("scheduler"))
        n = len(frame)
        metrics = {"results": summaries(frame, mc, params["seed"]), "rollouts_total": n, "wall_seconds": seconds,
                   "rollouts_per_second": n / seconds, "workers": mc["workers"], "backend": mc["backend"],
                   "chunk": mc["chunk"], "memory": memory, "plant_gp": plant_gp_accuracy(params),
                   "correlation": {p: plant_correlation(d) for p, d in mc["plants"].items()},
                   "delta": config.section(params, "mpc", "delta"), "p_def": config.section(params, "mpc", "p_def"),
                   "solver": config.section(params, "mpc", "solver", "name"),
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
                fans = {c: (pct[(scenario, plant, c, metrics["p_def"])],
                            metrics["results"][scenario][plant][c]["rollouts"]) for c in mc["controllers"]}
                path = fig_dir / f"gap_fan_{scenario}_{plant}.png"
                plots.save(plots.gap_fan(t, fans, delta, title=f"{scenario}, plant {plant}: HV-AV gap"), out.path(path))
                figures.append(path)
        out.json(config.MONTECARLO_METRICS, metrics)
    flat = {f"{s}.{p}.{c}.{k}": (v["value"] if isinstance(v, dict) else v)
            for s, ps in metrics["results"].items() for p, cs in ps.items() for c, m in cs.items()
            for k, v in m.items() if k not in ("p_def", "confidence")}
    tracking.log_run(experiment="closed-loop-montecarlo", run_name="montecarlo",
                     params={**mc, "mpc.p_def": metrics["p_def"], "dataset": config.section(params, "data", "dataset")},
                     metrics={**flat, "rollouts_per_second": metrics["rollouts_per_second"],
                              "wall_seconds": seconds}, artifacts=[config.MONTECARLO_METRICS, *figures],
                     tags={"stage": "montecarlo"})
    return metrics


def main_sweep(params):
    mc = config.section(params, "montecarlo")
    sw = mc["sweep"]
    scenario, plant = sw["scenario"], sw["plant"]
    main_metrics = json.loads(config.MONTECARLO_METRICS.read_text())["results"]
    try:
        others = {c: main_metrics[scenario][plant][c] for c in ("nominal", "csm") if c in mc["controllers"]}
    except KeyError:
        raise PipelineError(f"{config.MONTECARLO_METRICS}: no {scenario}/{plant} results; montecarlo.sweep must "
                            "name a scenario and plant of montecarlo.scenarios / montecarlo.plants") from None
    tasks = [t for p_def in sw["p_def"] for t in make_tasks(params, scenario, plant, "gp", sw["rollouts"], p_def)]
    path = config.FIGURES / "montecarlo_sweep" / "tradeoff.png"
    with Staged() as out:
        frame, _, seconds, memory = run_collect(tasks, out.path(config.MONTECARLO_SWEEP_ROWS), steps_of(params),
                                                mc["workers"], mc["backend"], desc="p_def sweep",
                                                scheduler=mc.get("scheduler"))
        gp = {f"{p_def:g}": summarise_group(g, mc, params["seed"]) for p_def, g in frame.groupby("p_def", sort=True)}
        metrics = {"scenario": scenario, "plant": plant, "rollouts": sw["rollouts"], "gp": gp, "others": others,
                   "wall_seconds": seconds, "rollouts_per_second": len(frame) / seconds, "memory": memory}
        plots.save(plots.tradeoff(gp, others, title=f"{scenario}, plant {plant}: safety vs efficiency"), out.path(path))
        out.json(config.MONTECARLO_SWEEP_METRICS, metrics)
    return metrics


def main_profiles(params):
    """Stage ``montecarlo_profiles``: the like-for-like costs and the published tightening units, measured.

    ``montecarlo.compare.like_for_like``: nominal and GP-MPC under that profile (one scenario and plant)
    beside the same controllers under ``mpc.profile`` (today's run, ``montecarlo.json``); does the GP-MPC
    still travel farther and keep a larger gap when both share one cost?  ``montecarlo.compare.tightening``:
    the GP-MPC with the standard-deviation tightening on one plant in every scenario, beside the variance
    form: its margin and P(step).
    """
    mc = config.section(params, "montecarlo")
    cmp_ = mc["compare"]
    base = json.loads(config.MONTECARLO_METRICS.read_text())["results"]
    n = cmp_["rollouts"]
    lf, tg = cmp_["like_for_like"], cmp_["tightening"]
    tasks = [t for c in ("nominal", "gp") for t in make_tasks(params, lf["scenario"], lf["plant"], c, n,
                                                              profile=lf["profile"], label=f"{c}@{lf['profile']}")]
    tasks += [t for scenario in mc["scenarios"]
              for t in make_tasks(params, scenario, tg["plant"], "gp", n, label="gp@std", tightening="std")]
    with Staged() as out:
        frame, _, seconds, memory = run_collect(tasks, out.path(config.MONTECARLO_PROFILES_ROWS), steps_of(params),
                                                mc["workers"], mc["backend"], desc="profiles",
                                                scheduler=mc.get("scheduler"))
        res = summaries(frame, mc, params["seed"])
        today = {c: base[lf["scenario"]][lf["plant"]][c] for c in ("nominal", "gp")}
        shared = {c: res[lf["scenario"]][lf["plant"]][f"{c}@{lf['profile']}"] for c in ("nominal", "gp")}

        def verdict(r):
            d = r["gp"]["distance_av1"]["value"] - r["nominal"]["distance_av1"]["value"]
            g = r["gp"]["min_gap_p5"]["value"] - r["nominal"]["min_gap_p5"]["value"]
            return {"distance_gp_minus_nominal": d, "min_gap_p5_gp_minus_nominal": g, "gp_farther": d > 0,
                    "gp_larger_gap": g > 0}

        metrics = {"rollouts": n, "wall_seconds": seconds, "memory": memory,
                   "like_for_like": {"scenario": lf["scenario"], "plant": lf["plant"], "profile": lf["profile"],
                                     "today": today, "shared_cost": shared,
                                     "gp_vs_nominal_today": verdict(today), "gp_vs_nominal_shared_cost": verdict(shared)},
                   "tightening": {"plant": tg["plant"], "p_def": config.section(params, "mpc", "p_def"),
                                  "scenarios": {s: {"variance": base[s][tg["plant"]]["gp"],
                                                    "std": res[s][tg["plant"]]["gp@std"]} for s in mc["scenarios"]}}}
        out.json(config.MONTECARLO_PROFILES_METRICS, metrics)
    return metrics
