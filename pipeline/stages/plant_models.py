"""Stage ``plant_models``: the HV models of the Monte-Carlo mismatch plants -> models/plants/.

The pooled fitted TF with its own GP (``fitted_tf``), each driver's TF and GP with the controller facing it
(``lodo``), the humans who answer the gap (``own_gap``, ``lodo_gap``), the controllers' residual models and the
own plant's table and correlation: docs/montecarlo.md ("What plant_models writes") lists every file.  The plan
of jobs is :mod:`pipeline.study.plant_jobs`, a task :func:`pipeline.study.gp_training.train_job`, the writing
:func:`pipeline.study.plant_files.write_model`; here the settings are read, the pool runs the plan's two rounds, and
the summary, residual models and metrics are assembled.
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
from pipeline.gp.residuals import ar1, standardised_residuals
from pipeline.gp.settings import GPVariant
from pipeline.montecarlo.settings import population_drivers
from pipeline.study.artifacts import PLANTS, arx_entry, load_gp, spacing_drivers
from pipeline.study.gp_training import check_parallel, discrepancies, planned, train_job
from pipeline.study.plant_files import write_model
from pipeline.study.plant_jobs import Job, PlantModels, Warm, fold_controller, phases, plan_jobs

log = logging.getLogger(__name__)


def main(params):
    s = PlantModels.from_params(params)
    runs = pd.read_parquet(config.RUNS)
    arx_data = json.loads(config.ARX_JSON.read_text())
    drivers = sorted(runs.driver.unique())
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
    summary = {"drivers": drivers, "models": {}, "grids": {}}
    metrics = {}
    residuals = {"lodo": {}}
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
        for job in jobs:   # the summary in the jobs' order, whatever finished first
            name, record = job.name, done[job.name]
            summary["models"][name] = record["summary"]
            if "holdout" in record:   # the spacing model + GP, one step ahead on the test runs (eq. 9b)
                metrics.setdefault("spacing_one_step", {})[name] = {"gp": job.variant, **record["holdout"]}
            if "grid" in record:
                summary["grids"][name] = record["grid"]
            if name == "own_gap/controller":    # the gap-predicting controller's residual model
                residuals.setdefault("gap", {"lodo": {}})["pooled"] = record["ar1"]
            elif fold_controller(name):   # the fold's controller learnt its residual model from its drivers
                family, d = fold_controller(name)        # lodo or lodo_gap, and the fold's first driver
                into = residuals["lodo"] if family == "lodo" else residuals.setdefault("gap", {"lodo": {}})["lodo"]
                for other in held[d][1:]:   # the fold's other drivers get the same controller
                    summary["models"][f"{family}/{other}/controller"] = {**record["summary"], "same_as": name}
                    into[other] = record["ar1"]
                into[d] = record["ar1"]
        source, plant_gp = s.arx_source, s.plant_gp
        entry = arx_entry(arx_data, source)
        out.json(PLANTS / "own" / "arx.json", {"source": source, "c": entry["c"], "b": entry["b"], "tf": entry["tf"],
                                              "gp_dir": str(config.GP_MODELS / plant_gp)})
        if training.form["form"] == "grid":
            grid, err = mine["own_grid"]["grid"]
            grid.save(out.path(PLANTS / "own" / "grid.npz"))
            summary["grids"]["own"] = err.to_dict()
        summary["grids"] = dict(sorted(summary["grids"].items()))
        disc = pd.read_parquet(config.DISCREPANCY)
        rho = mine["own_residuals"]["ar1"]["rho"]
        summary["correlation"] = {"estimated": rho, "of": f"models/gp/{plant_gp}",
                                  "method": "lag-1 autocorrelation of standardised one-step residuals, train runs"}
        # the controllers' residual model: their own GP on the data it was trained on, pooled and per driver
        ctrl_gp_name = s.controller_gp
        z = standardised_residuals(disc, load_gp(ctrl_gp_name))
        driver_of = dict(runs.groupby("run_id").driver.first())
        residuals.update({"of": f"models/gp/{ctrl_gp_name}", "pooled": ar1(list(z.values())),
                          "drivers": {d: ar1([v for r, v in z.items() if driver_of[r] == d])
                                      for d in drivers if any(driver_of[r] == d for r in z)},
                          "method": "AR(1) fit of the standardised one-step residuals (pipeline/gp/residuals.py)"})
        gap_pooled_folds = plan.gap_pooled_folds
        for d in sorted(gap_pooled_folds):   # folds that face the pooled gap-predicting controller: no model of their own
            summary["models"][f"lodo_gap/{d}/controller"] = {
                "same_as": "own_gap/controller",
                "why": f"no run of {d} has positions: no spacing model saw the driver, so the pooled one is its fold's"}
            residuals["gap"]["lodo"][d] = {**residuals["gap"]["pooled"], "same_as": "own_gap/controller"}
        pooled = {"lodo_gap": sorted(gap_pooled_folds)} if gap_pooled_folds else {}
        if pooled:
            summary["pooled_folds"] = pooled
        out.json(PLANTS / "residuals.json", residuals)
        out.json(PLANTS / "noise.json", summary["correlation"])
        out.json(PLANTS / "summary.json", summary)
        out.json(config.PLANT_METRICS, {**metrics, "models": summary["models"], "correlation": summary["correlation"],
                                        **({"pooled_folds": pooled} if pooled else {})})
    return summary
