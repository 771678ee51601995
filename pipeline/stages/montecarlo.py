"""Stage ``montecarlo``: safety measured over seeded stochastic rollouts.

For each scenario x plant x controller of the ``montecarlo``
params, ``rollouts`` closed loops against a stochastic HV, run in lockstep
chunks on the workers (:mod:`pipeline.montecarlo.tasks`); writes
``reports/metrics/montecarlo.json`` (metrics with 95% intervals, wall time,
rollouts per second, peak memory), ``reports/montecarlo/rollouts.parquet``
(one row per rollout, streamed), ``reports/montecarlo/gap_percentiles.npz``
(the 5/25/50/75/95 % gap per step and configuration) and the figures in
``reports/figures/montecarlo/``, and logs one MLflow parent run with one child
run per scenario x plant x controller (the same metric names in every child, so
the UI compares them as rows).

Plants (``montecarlo.plants``, :func:`pipeline.montecarlo.plants.plant_folds`): ``own`` is
the controller's ARX with the ``mpc.plant_gp`` GP; ``fitted_tf`` and
``leave_one_driver_out`` come from ``plant_models``.  Under
``leave_one_driver_out`` rollout ``i`` is driver ``i mod n_drivers``, and every
controller gets that fold's models (the TF and GP of the other drivers; CSM
uses no HV model).  ``plant_health`` in the metrics names, per plant, any of its GPs whose fit is
degenerate (``health.json``, :mod:`pipeline.gp.health`), and the stage warns of it.
"""

import logging
import time

import numpy as np
from scipy.stats import norm

from pipeline.common import config
from pipeline.common.atomic import Staged
from pipeline.montecarlo.collector import PERCENTILES, run_collect
from pipeline.montecarlo.outputs import (
    EXPERIMENT,
    calibration_table,
    children,
    mc_view,
    paired,
    plant_gp_accuracy,
    summaries,
)
from pipeline.montecarlo.plants import plant_correlation, plant_health
from pipeline.montecarlo.settings import MonteCarlo
from pipeline.montecarlo.tasks import make_tasks
from pipeline.report import figures as plots
from pipeline.tracking import runs as mlruns

SOURCE = "pipeline/stages/montecarlo.py"
log = logging.getLogger(__name__)


def main(params):
    started = time.time()
    settings = MonteCarlo.from_params(params)
    mc = settings.section   # as written, for the records (MLflow's run parameters, the metrics' raw values)
    cl = settings.closed_loop
    tasks = [t for scenario in settings.scenarios for plant in settings.plants for controller in settings.controllers
             for t in make_tasks(settings, scenario, plant, controller, settings.rollouts,
                                 calibrate=settings.calibration)]
    for plant, datasets in settings.skipped_plants.items():
        log.info("montecarlo: plant %s left out (its datasets: %s)", plant, ", ".join(datasets))
    health = {plant: plant_health(settings, d) for plant, d in settings.plants.items()}
    for plant, h in health.items():
        if h["degenerate"]:
            log.warning("montecarlo: plant %s uses %d degenerate GP fit(s) (%s; see their health.json): its rows "
                        "are marked in the metrics and the report", plant, len(h["degenerate"]),
                        ", ".join(h["degenerate"][:3]) + (" ..." if len(h["degenerate"]) > 3 else ""))
    rows_path = config.MONTECARLO / "rollouts.parquet"
    p_def = cl.base.p_def
    with Staged() as out:
        c = run_collect(tasks, out.path(rows_path), cl.steps, settings.workers, settings.backend,
                        scheduler=settings.scheduler, budget=settings.budget())
        frame, pct, n = c.frame, c.percentiles, len(c.frame)
        v_max = cl.base.v_max
        metrics = {"results": summaries(frame, settings), "gap_prediction": paired(frame, settings),
                   "rollouts_total": n, "wall_seconds": c.seconds,
                   "rollouts_per_second": n / c.seconds, "workers": settings.workers, "backend": settings.backend,
                   "chunk": settings.chunk, "memory": c.memory, "plant_gp": plant_gp_accuracy(settings.plant_gp),
                   "correlation": {p: plant_correlation(d) for p, d in settings.plants.items()},
                   "plant_health": health, "plants_left_out": settings.skipped_plants,
                   "hv_speed_limit": mc["hv_speed_limit"], "v_max": v_max,
                   "delta": cl.base.delta, "p_def": p_def,
                   "solver": cl.base.solver, "controllers": list(settings.controllers),
                   "calibration": {"band": float(norm.ppf(p_def)), "per": calibration_table(c.calibration)},
                   "ci_method": "proportions: Clopper-Pearson; others: percentile bootstrap over rollouts"}
        fig_dir = config.FIGURES / "montecarlo"
        figures = []
        delta = metrics["delta"]
        t = np.arange(cl.steps) * cl.T
        with open(out.path(config.MONTECARLO / "gap_percentiles.npz"), "wb") as f:
            np.savez_compressed(f, percentiles=np.array(PERCENTILES),
                                **{"/".join(map(str, k)): v for k, v in sorted(pct.items())})
        for scenario in settings.scenarios:
            sub = frame[frame.scenario == scenario]
            path = fig_dir / f"min_gap_{scenario}.png"
            plots.save(plots.min_gap_histograms(sub, settings.plants, settings.controllers, delta,
                                                title=f"{scenario}: minimum HV-AV gap after the first "
                                                      f"{cl.exclude_start} s"),
                       out.path(path))
            figures.append(path)
            for plant in settings.plants:
                fans = {name: (pct[(scenario, plant, name, p_def)], metrics["results"][scenario][plant][name]["rollouts"])
                        for name in settings.controllers}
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
    mlruns.log_run(experiment=EXPERIMENT, run_name="montecarlo",
                     params={**mc, "mpc.p_def": p_def, "dataset": config.section(params, "data", "dataset")},
                     metrics={"rollouts_total": n, "rollouts_per_second": metrics["rollouts_per_second"],
                              "wall_seconds": c.seconds, "main_maxrss_kb": c.memory.get("main_maxrss_kb")},
                     artifacts=[config.MONTECARLO_METRICS, *figures], tags={"stage": "montecarlo"},
                     source=SOURCE, entry_point="montecarlo", start_time=started,
                     children=children(metrics["results"], "montecarlo",
                                       {"rollouts_per_configuration": settings.rollouts}),
                     view=mc_view("configurations", "Monte Carlo: scenario x plant x controller, grouped by plant",
                                  "tags.stage = 'montecarlo' and tags.configuration = 'true'", "plant"))
    return metrics
