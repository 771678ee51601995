"""How ``plant_models`` writes its models: each trained model's ARX (or spacing model), GP and health as it
arrives (:func:`write_model`), then the own plant, the summary, the residual models and the metrics
(:func:`write_summary`; docs/montecarlo.md, "What plant_models writes")."""

import logging

import pandas as pd

from pipeline.common import config
from pipeline.gp.health import verdict
from pipeline.gp.residuals import ar1, standardised_residuals
from pipeline.study.artifacts import PLANTS, arx_entry, load_gp
from pipeline.study.gp_training import hv_model
from pipeline.study.plant_jobs import WARM_SOURCES, Warm, fold_controller

log = logging.getLogger(__name__)


def write_model(out, job, result, arx_data, held):
    """Write one trained ``plant_models`` model (a :func:`pipeline.study.gp_training.train_job` result) into the
    staging area ``out`` (:class:`pipeline.common.atomic.Staged`).

    A fold's controller is also filed under the fold's other drivers (``held``: each driver's fold).
    Returns what the summary needs of it: its ``summary`` entry and, when present, its ``holdout``
    scores, its grid's error (``grid``), its residuals' AR(1) fit (``ar1``) and, for a controller or a pooled plant,
    its hyperparameters (``start``, the warm start of the fits that follow it).
    """
    name, source = job.name, job.source
    gp, est, health = result["gp"], result["estimate"], result["health"]
    if source.startswith("spacing:"):
        model = hv_model(source, job.training)[2]
        arx_json = {"source": source, "c": list(model.arx.c), "b": list(model.arx.b), "s": list(model.s),
                    "g0": model.g0, "h": model.h}
    else:
        entry = arx_entry(arx_data, source)
        arx_json = {"source": source, "c": entry["c"], "b": entry["b"], "tf": entry["tf"]}
    targets = [(name, source)]
    if fold_controller(name):   # the fold's other drivers: its twins
        family, d = fold_controller(name)
        prefix = "without:" if family == "lodo" else "spacing:without:"
        targets += [(f"{family}/{other}/controller", f"{prefix}{other}") for other in held[d][1:]]
    for target, target_source in targets:
        directory = PLANTS / target
        out.json(directory / "arx.json", {**arx_json, "source": target_source})
        gp.save_to(out.path(directory / "portable.npz"), out.path(directory / "portable.json"))
        out.json(directory / "health.json", health)
    if health["degenerate"]:
        log.warning("plant_models %s: %s", name, verdict(health))
    record = {"summary": {"arx_source": source, "gp": job.variant, "n_train": est.n, "n_available": est.n_available,
                          "runs": sorted(job.runs.run_id.unique()), "noise": gp.noise,
                          "degenerate": health["degenerate"], "refit": health["refit"],
                          "evaluations": result["evaluations"],
                          **({"warm_start": job.warm.source} if job.warm is not None else {})}}
    record.update({k: result[k] for k in ("holdout", "ar1") if k in result})
    if "grid" in result:
        grid, err = result["grid"]
        grid.save(out.path(PLANTS / name / "grid.npz"))
        record["grid"] = err.to_dict()
    if name.endswith("/controller") or name in WARM_SOURCES.values():
        record["start"] = Warm.start_of(gp)   # the hyperparameters the fits that follow it start from
    return record


def write_summary(out, plan, done, mine, s, runs, arx_data):
    """``models/plants``' own plant, summary, residual models and noise, and the stage's metrics, from the models
    written (``done``: :func:`write_model`'s records by name) and the own plant's tasks (``mine``); the summary.

    The summary lists the models in the plan's order, whatever finished first; a fold's controller is listed
    under each of its drivers (``same_as``), and a fold no spacing model saw faces ``own_gap/controller``.
    """
    jobs, held, training = plan.jobs, plan.held, s.training
    drivers = sorted(runs.driver.unique())
    summary = {"drivers": drivers, "models": {}, "grids": {}}
    metrics = {}
    residuals = {"lodo": {}}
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
    if training.form.form == "grid":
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
