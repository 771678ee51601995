"""Stage ``plant_models``: the HV models of the Monte-Carlo mismatch plants -> models/plants/.

The pooled fitted TF with its own GP (``fitted_tf``), each driver's TF and GP with the controller facing it
(``lodo``), the humans who answer the gap (``own_gap``, ``lodo_gap``), the controllers' residual models and the
own plant's table and correlation: docs/montecarlo.md ("What plant_models writes") lists every file.  The plan
of jobs is :mod:`pipeline.study.plant_jobs`, a task :func:`pipeline.study.gp_training.train_job`, the writing
:func:`pipeline.study.plant_files.write_model` and ``write_summary``; here the settings are read once and the pool
runs the plan's two rounds.
"""

import json
from dataclasses import replace

import pandas as pd

from pipeline.common import config
from pipeline.common.atomic import Staged
from pipeline.common.peak import settle, trim
from pipeline.common.pool import map_unordered
from pipeline.common.progress import progress
from pipeline.study.artifacts import load_gp, spacing_drivers
from pipeline.study.gp_training import sized, train_job
from pipeline.study.plant_files import write_model, write_summary
from pipeline.study.plant_jobs import PlantModels, Warm, phases, plan_jobs


def main(params):
    s = PlantModels.from_params(params)
    runs = pd.read_parquet(config.RUNS)
    arx_data = json.loads(config.ARX_JSON.read_text())
    plan = plan_jobs(runs, arx_data, spacing_drivers(), s.used, s)
    sizes = sized(plan.jobs, s.training, s.workers, s.memory_gb)
    stored = Warm.of(f"models/gp/{s.controller}", load_gp(s.controller), int(s.kfold_iterations),
                     every_step=True) if plan.kfold else None
    first, then = phases(plan, sizes, stored, s.own_jobs(), s.training)
    settle()   # what lives through the stage out of the collector's view: trim() after each model is cheap
    with Staged() as out:
        done = {}   # name -> what the summary needs; each model's files are written as it arrives
        mine = {}   # the own plant's residual fit and table
        with progress(total=len(plan.jobs), desc="plant models", unit="model") as bar:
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
                    done[tasks[n].name] = write_model(out, tasks[n], result, arx_data, held=plan.held)
                    del result   # the GP's factor and table are on disk: not held while the others train
                    trim()
                    bar.update(1)
        return write_summary(out, plan, done, mine, s, runs, arx_data)
