"""Stage ``montecarlo_sweep``: GP-MPC over ``sweep.p_def`` at each entry of ``sweep.runs`` (a scenario, a plant and
the controllers swept there), beside the nominal and CSM points of ``montecarlo``: the safety-efficiency trade-off
under a human who never answers the gap and under one who does (``reports/metrics/montecarlo_sweep.json``,
``tradeoff_<scenario>_<plant>.png``); one MLflow parent run with a child per scenario x plant x controller x p_def.
"""

import json
import time

from pipeline.common import config
from pipeline.common.atomic import Staged
from pipeline.common.errors import PipelineError
from pipeline.montecarlo.collector import run_collect
from pipeline.montecarlo.outputs import (
    EXPERIMENT,
    children,
    mc_view,
    summarise_group,
)
from pipeline.montecarlo.settings import MonteCarlo
from pipeline.montecarlo.tasks import make_tasks
from pipeline.report import figures as plots
from pipeline.tracking import runs as mlruns

SOURCE = "pipeline/stages/montecarlo_sweep.py"


def main(params):
    started = time.time()
    settings = MonteCarlo.from_params(params)
    sw = settings.sweep
    swept = sw.runs
    main_metrics = json.loads(config.MONTECARLO_METRICS.read_text())["results"]
    others = {}
    for scenario, plant, _ in swept:
        try:
            others[scenario, plant] = {c: main_metrics[scenario][plant][c] for c in ("nominal", "csm")
                                       if c in settings.controllers}
        except KeyError:
            raise PipelineError(f"{config.MONTECARLO_METRICS}: no {scenario}/{plant} results; montecarlo.sweep.runs "
                                "must name scenarios and plants of montecarlo.scenarios / montecarlo.plants") from None
    tasks = [t for scenario, plant, names in swept for name in names for p_def in sw.p_def
             for t in make_tasks(settings, scenario, plant, name, sw.rollouts, p_def)]
    fig_dir = config.FIGURES / "montecarlo_sweep"
    paths = {(scenario, plant): fig_dir / f"tradeoff_{scenario}_{plant}.png" for scenario, plant, _ in swept}
    with Staged() as out:
        c = run_collect(tasks, out.path(config.MONTECARLO_SWEEP_ROWS), settings.closed_loop.steps, settings.workers,
                        settings.backend, budget=settings.budget(), desc="p_def sweep", scheduler=settings.scheduler)
        runs = []
        for scenario, plant, names in swept:
            rows = c.frame[(c.frame.scenario == scenario) & (c.frame.plant == plant)]
            curves = {name: {f"{p_def:g}": summarise_group(g, settings)
                             for p_def, g in rows[rows.controller == name].groupby("p_def", sort=True)}
                      for name in names}
            runs.append({"scenario": scenario, "plant": plant, "curves": curves, "others": others[scenario, plant]})
            plots.save(plots.tradeoff(curves, others[scenario, plant], title=f"{scenario}, plant {plant}: p_def sweep"),
                       out.path(paths[scenario, plant]))
        metrics = {"rollouts": sw.rollouts, "p_def": list(sw.p_def), "runs": runs, "wall_seconds": c.seconds,
                   "rollouts_per_second": len(c.frame) / c.seconds, "memory": c.memory}
        out.json(config.MONTECARLO_SWEEP_METRICS, metrics)
    kids = [child for r in runs for name, by_p in r["curves"].items() for p_def, m in by_p.items()
            for child in children({r["scenario"]: {r["plant"]: {f"{name}@p_def={p_def}": m}}}, "montecarlo_sweep")]
    mlruns.log_run(experiment=EXPERIMENT, run_name="montecarlo-sweep",
                     params={"sweep": settings.section["sweep"], "dataset": config.section(params, "data", "dataset")},
                     metrics={"rollouts_total": len(c.frame), "rollouts_per_second": metrics["rollouts_per_second"],
                              "wall_seconds": c.seconds},
                     artifacts=[config.MONTECARLO_SWEEP_METRICS, *paths.values()], tags={"stage": "montecarlo_sweep"},
                     source=SOURCE, entry_point="montecarlo_sweep", start_time=started, children=kids,
                     view=mc_view("sweep", "p_def sweep: one row per scenario x plant x controller x p_def",
                                  "tags.stage = 'montecarlo_sweep' and tags.configuration = 'true'", "plant"))
    return metrics

