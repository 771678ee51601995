"""Stage ``plant_models``: the HV models of the Monte-Carlo mismatch plants -> models/plants/.

The pooled fitted TF with its own GP (``fitted_tf``), each driver's TF and GP with the controller facing it
(``lodo``), the humans who answer the gap (``own_gap``, ``lodo_gap``), the controllers' residual models and the
own plant's table and correlation: docs/montecarlo.md ("What plant_models writes") lists every file.  The plan
of jobs is :mod:`pipeline.study.plant_jobs`, a task :func:`pipeline.study.gp_training.train_job`, the writing
:func:`pipeline.study.plant_files.write_model` and ``write_summary``; here the settings are read once and the pool
runs the plan's two rounds.
"""

import json
import logging
from dataclasses import replace

import pandas as pd

from pipeline.common import config
from pipeline.common.atomic import Staged
from pipeline.common.peak import settle, trim
from pipeline.common.pool import map_unordered
from pipeline.common.progress import progress
from pipeline.gp.settings import GPVariant
from pipeline.montecarlo.settings import population_drivers
from pipeline.study.artifacts import load_gp, spacing_drivers
from pipeline.study.gp_training import check_parallel, discrepancies, planned, train_job
from pipeline.study.plant_files import write_model, write_summary
from pipeline.study.plant_jobs import Job, PlantModels, Warm, phases, plan_jobs

log = logging.getLogger(__name__)


def main(params):
    s = PlantModels.from_params(params)
    runs = pd.read_parquet(config.RUNS)
    arx_data = json.loads(config.ARX_JSON.read_text())
    used = {p.get("model") for p in s.plants.values()}   # the gap plants are trained when a plant uses them
    used |= {population_drivers(p) for p in s.plants.values() if p.get("model") == "population"}
    plan = plan_jobs(runs, arx_data, spacing_drivers(), used, s)
    jobs, held, training = plan.jobs, plan.held, s.training
    # every model sized (and refused) before the first is trained, from its training rows alone: the rows do not
    # depend on the model, so no free run is simulated here; each task builds its model's table once
    sizes = {j.name: planned(j.gp, discrepancies(j.runs, None, training, j.all_splits), training.seed,
                             f"plant_models {j.name}", timed=False, level=None)[3] for j in jobs}
    largest = max(sizes, key=lambda k: sizes[k].peak_bytes)
    check_parallel(sizes, s.workers, s.memory_gb)
    log.info("plant_models: %d GPs on %d worker(s); the largest, %s: %s", len(sizes), s.workers, largest,
             sizes[largest].line())
    stored = Warm.of(f"models/gp/{s.controller}", load_gp(s.controller), int(s.kfold_iterations),
                     every_step=True) if plan.kfold else None
    # the own plant's GP is models/gp/<plant_gp>, trained once by train_gp: its residual fit (the longest of the
    # two on many drivers) and its table run on the pool beside the models trained here
    own_gp = GPVariant(name=s.plant_gp)   # models/gp/<plant_gp> as train_gp made it: loaded, not trained here
    own = [Job("own", None, s.arx_source, own_gp, False, training=training, task="own_residuals")]
    if training.form["form"] == "grid":
        own.append(Job("own", None, s.arx_source, own_gp, False, training=training, task="own_grid"))
    first, then = phases(plan, sizes, stored, own, training)
    settle()   # what lives through the stage out of the collector's view: trim() after each model is cheap
    with Staged() as out:
        done = {}   # name -> what the summary needs; each model's files are written as it arrives
        mine = {}   # the own plant's residual fit and table
        with progress(total=len(jobs), desc="plant models", unit="model") as bar:
            for phase in ("first", "then"):
                tasks = first if phase == "first" else [   # every job of the second phase starts from a first one
                    replace(t, warm=replace(plan.after[t.name], start=done[plan.after[t.name].source]["start"]))
                    for t in then]
                if not tasks:
                    continue
                for n, result in map_unordered(train_job, tasks, s.workers, s.backend, s.scheduler):
                    if tasks[n].task != "train":
                        mine[tasks[n].task] = result
                        continue
                    done[tasks[n].name] = write_model(out, tasks[n], result, arx_data, held)
                    del result   # the GP's factor and table are on disk: not held while the others train
                    trim()
                    bar.update(1)
        summary = write_summary(out, plan, done, mine, s, runs, arx_data)
    return summary
