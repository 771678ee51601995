"""Stage ``montecarlo_sweep``: GP-MPC over ``sweep.p_def`` on one scenario and plant,
beside the nominal and CSM points of ``montecarlo``: the safety-efficiency
trade-off (``reports/metrics/montecarlo_sweep.json``, ``tradeoff.png``); one
MLflow parent run with a child per controller x p_def.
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
    mc = config.section(params, "montecarlo")
    settings = MonteCarlo.from_params(params)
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
             for t in make_tasks(settings, scenario, plant, name, sw["rollouts"], p_def)]
    path = config.FIGURES / "montecarlo_sweep" / "tradeoff.png"
    with Staged() as out:
        c = run_collect(tasks, out.path(config.MONTECARLO_SWEEP_ROWS), settings.closed_loop.steps, settings.workers,
                        settings.backend, budget=settings.budget(), desc="p_def sweep", scheduler=settings.scheduler)
        curves = {name: {f"{p_def:g}": summarise_group(g, settings)
                         for p_def, g in c.frame[c.frame.controller == name].groupby("p_def", sort=True)}
                  for name in names}
        metrics = {"scenario": scenario, "plant": plant, "rollouts": sw["rollouts"], "gp": curves.get("gp", {}),
                   "curves": curves, "others": others, "wall_seconds": c.seconds,
                   "rollouts_per_second": len(c.frame) / c.seconds, "memory": c.memory}
        plots.save(plots.tradeoff(curves, others, title=f"{scenario}, plant {plant}: p_def sweep"), out.path(path))
        out.json(config.MONTECARLO_SWEEP_METRICS, metrics)
    kids = [child for name, by_p in curves.items() for p_def, m in by_p.items()
            for child in children({scenario: {plant: {f"{name}@p_def={p_def}": m}}}, "montecarlo_sweep")]
    mlruns.log_run(experiment=EXPERIMENT, run_name="montecarlo-sweep",
                     params={"sweep": sw, "dataset": config.section(params, "data", "dataset")},
                     metrics={"rollouts_total": len(c.frame), "rollouts_per_second": metrics["rollouts_per_second"],
                              "wall_seconds": c.seconds},
                     artifacts=[config.MONTECARLO_SWEEP_METRICS, path], tags={"stage": "montecarlo_sweep"},
                     source=SOURCE, entry_point="montecarlo_sweep", start_time=started, children=kids,
                     view=mc_view("sweep", "p_def sweep: one row per controller x p_def",
                                  "tags.stage = 'montecarlo_sweep' and tags.configuration = 'true'", "controller"))
    return metrics
