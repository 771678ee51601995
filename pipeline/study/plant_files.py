"""How ``plant_models`` writes one trained model: its ARX (or spacing model), its GP, its health, and what the
summary keeps of it (docs/montecarlo.md, "What plant_models writes")."""

import logging

from pipeline.gp.health import verdict
from pipeline.study.artifacts import PLANTS, arx_entry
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
