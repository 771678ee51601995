"""Stage ``plant_models``: the HV models of the Monte-Carlo mismatch plants -> models/plants/.

``fitted_tf/``
    the pooled fitted TF's ARX with an exact-form GP (``montecarlo.mismatch_gp.plant``)
    trained on its own discrepancies (eq. 10) of the train runs: a human that is
    modelled as well as the controller's, but by another structure.
``lodo/<driver>/plant`` and ``lodo/<driver>/controller``
    leave one driver out: the plant is that driver's own TF (``identify``'s
    per-driver fit) with a GP trained on that driver's runs only; the controller
    gets the TF fitted to every other driver and a GP
    (``montecarlo.mismatch_gp.controller``) trained on their runs.  With more than
    ``identify.groups.kfold_above`` drivers there is one controller per k-fold; it
    starts at the hyperparameters of the study's ``models/gp/<controller>`` (trained
    on the train runs by ``train_gp``) and takes ``mismatch_gp.kfold_iterations``
    optimiser steps.
``own_gap/`` and ``lodo_gap/<driver>``
    humans who answer the gap: the pooled spacing model of ``identify_spacing`` with a GP
    trained on its discrepancies (eq. 10, the model's free run with its own position) of the
    train runs, and each driver's spacing model with a GP on that driver's runs; ``arx.json``
    also holds the spacing input (``s``, ``g0``, ``h``).  Written when a ``montecarlo.plants``
    entry uses them and some run has positions.
``own_gap/controller`` and ``lodo_gap/<driver>/controller``
    the models of a controller whose prediction answers the gap (an ``mpc.variants`` entry with
    ``spacing_prediction: true``): the pooled spacing model with a ``mismatch_gp.controller`` GP on
    its discrepancies of the train runs, and, facing driver d, the spacing model fitted to the other
    drivers (``identify_spacing``'s leave-one-driver-out fit) with a GP on their runs.  With k-fold
    controllers these start at ``own_gap/controller``'s hyperparameters (trained first) and take
    ``mismatch_gp.kfold_iterations`` steps, as the velocity-only folds start at ``models/gp/<controller>``'s.
    A fold whose drivers have no run with positions (a velocity-only log added as a driver) has no spacing fit
    without them, and no spacing model ever saw them: its controller is ``own_gap/controller`` itself, with its
    residual model (``same_as`` in ``summary.json``, listed under ``pooled_folds``), not a second copy of it.
``summary.json``
    the models, their training sets and the grids' errors.
``reports/metrics/plant_models.json``
    the stage's metrics: for the pooled spacing model's GPs, their one-step hold-out scores on the
    test runs (``spacing_one_step``, eq. 9b as ``train_gp`` scores the ARX+GP), and the models'
    training-set sizes and noise.
``own/``
    the controller's own HV model as the plant (``hv_model.arx_source`` and the
    ``mpc.plant_gp`` GP, referenced by ``gp_dir``).
``residuals.json``
    the controllers' model of the HV's deviation: the AR(1) fit of their GP's
    standardised one-step residuals (``pooled`` and per driver, with intervals), and
    for each leave-one-driver-out fold the fit of that fold's controller GP on the
    other drivers' runs (so the controller facing driver d never sees d's data).
``noise.json``
    the lag-1 autocorrelation of the plant GP's standardised one-step residuals
    on the train runs at the sample rate: the AR(1) coefficient that
    ``correlation: estimated`` uses for temporally correlated draws.

Each model directory holds ``arx.json`` (eq. 3 coefficients), the GP's
``portable.npz``/``portable.json`` and ``health.json``: the fit checked for degeneracy under
``gp.health`` (:mod:`pipeline.gp.health`; a degenerate fit is refitted within its bounds, and a fit
still degenerate is flagged there, in ``summary.json`` and by the Monte Carlo that uses it).  GP training data are every
``gp_data.subsample``-th sample of the group's runs (all splits).  With
``montecarlo.plant_gp.form: grid`` every plant's GP is also tabulated
(``grid.npz``, :mod:`pipeline.gp.grid`; the spacing halved for a GP whose
interpolation error would exceed ``montecarlo.plant_gp.tolerance``) and the error
measured at probe states goes into ``summary.json`` (``grids``).  The models are trained
as independent tasks on ``montecarlo.workers`` processes (:mod:`pipeline.common.pool`),
the largest first (after the own plant's residual fit and table, which run there too), each on one torch thread (so the numbers do not depend on the
number of workers); they are written in a fixed order whatever finishes first.
"""

import json
import logging
from dataclasses import dataclass, replace

import pandas as pd
from linear_operator.utils.errors import NanError, NotPSDError

from pipeline.common import config
from pipeline.study.artifacts import PLANTS, arx_entry, load_arx, load_gp, load_spacing, plant_gp_form, resolve_gp
from pipeline.common.atomic import Staged
from pipeline.common.errors import PipelineError
from pipeline.gp.discrepancy import discrepancy_frame, training_arrays
from pipeline.gp.evaluate import holdout_one_step
from pipeline.gp.export import to_portable
from pipeline.gp.grid import tabulate_within
from pipeline.gp.health import verdict
from pipeline.gp.residuals import ar1, standardised_residuals
from pipeline.gp.train import fit
from pipeline.common.pool import map_unordered
from pipeline.common.peak import settle, trim
from pipeline.common.progress import progress
from pipeline.montecarlo.settings import population_drivers
from pipeline.study.gp_training import health_limits, planned
from pipeline.study.groups import unseen_folds
from pipeline.study.spacing import with_positions

log = logging.getLogger(__name__)


def hv_model(source, params):
    """``(arx, free_run, spacing)`` of a job's source: an ``hv_model.arx_source`` value or ``spacing:...``.

    A spacing source (:func:`pipeline.study.artifacts.load_spacing`) gives its ARX, the free run of a list of
    runs (side by side) that integrates the HV's position from each run's first logged one, and the discrete model.
    """
    if not str(source).startswith("spacing:"):
        return load_arx(source), None, None
    dt = params["sample_time"]
    model = load_spacing(source, dt, config.section(params, "discretise", "pade_order"))

    def free_run(groups):
        return model.free_runs([(g.v_leader.to_numpy(), g.p_leader.to_numpy(), float(g.p_follower.iloc[0]))
                                for g in groups], dt)

    return model.arx, free_run, model


def discrepancies(runs, source, params, all_splits):
    """The eq. (10) discrepancy table of ``runs`` against the model ``source`` (every split as training with
    ``all_splits``); with ``source`` None the same rows without a model's free run (enough to size the GP)."""
    table = runs.assign(split="train") if all_splits else runs
    arx, free_run, _ = hv_model(source, params) if source is not None else (None, None, None)
    return discrepancy_frame(table, arx, subsample=config.section(params, "gp_data", "subsample"),
                             offset=config.section(params, "gp_data", "offset"), free_run=free_run)


def tabulated(gp, form):
    """``(grid, error)`` of a plant GP under ``montecarlo.plant_gp`` (``form``; :func:`pipeline.gp.grid.tabulate_within`)."""
    return tabulate_within(gp, spacing=form["spacing"], margin=form["margin"], tolerance=form.get("tolerance"),
                           halvings=form.get("halvings", 2))


def train_model(frame, variant, params, where, warm=None):
    """A GP of ``variant`` trained on the discrepancies ``frame`` (sized and checked first); ``(gp, estimate, health)``.

    ``health``: :func:`pipeline.gp.train.fit`'s record under params ``gp.health`` (a degenerate fit refitted
    within its bounds).

    ``warm`` (:class:`Warm`) starts the optimiser at another fit's hyperparameters instead of
    ``gp.<variant>.init``, runs at most its number of steps (all of them with ``every_step``) and, with a
    ``gradient_tolerance``, stops when the largest gradient entry falls to it.  Returns also the number of loss
    evaluations training took.
    """
    p = config.section(params, "gp", variant)
    X, y, _, est = planned(variant, frame, p, config.section(params, "resources", "memory_gb"), params["seed"], where,
                           timed=False, level=logging.DEBUG)
    if warm is not None:
        start = warm.start
        p = dict(p, iterations=int(warm.steps), init={
            "outputscale": start["outputscale"], "noise": start["noise"],
            "lengthscale": float(start["lengthscale"][0]) if not p.get("ard") else list(start["lengthscale"])})
        if warm.gradient_tolerance:
            p["gradient_tolerance"] = float(warm.gradient_tolerance)
        if warm.every_step:   # no stop on the loss's change between two steps
            p["tolerance"] = 0.0
    limits = health_limits(config.section(params, "gp", "health"), training_arrays(frame)[0])
    res = fit(variant, X, y, p, seed=params["seed"], health=limits, where=where)
    return to_portable(variant, res.model, res.likelihood, X), est, res.health, res.iterations


@dataclass(frozen=True)
class Warm:
    """Where a fit starts: another fit's hyperparameters (``start``: outputscale, lengthscale (list), noise), named
    ``source`` (a model of this stage, or ``models/gp/<variant>``), at most ``steps`` optimiser steps, and the
    gradient stopping rule (``gradient_tolerance``; ``None``: the optimiser's default).  ``every_step``: take all
    ``steps``, however little the loss changes between two of them (a k-fold controller's Adam steps: its loss
    can stall for a step and go on falling, so the rule ``gp.<variant>.tolerance`` stopped such fits anywhere
    between 10 and 100 steps, wherever the last bits of a step fell)."""

    source: str
    start: dict
    steps: int
    gradient_tolerance: float = None
    every_step: bool = False

    @staticmethod
    def start_of(gp):
        """The hyperparameters a fit starts from, of ``gp`` (a :class:`pipeline.gp.portable.PortableGP`)."""
        return {"outputscale": float(gp.outputscale), "noise": float(gp.noise),
                "lengthscale": [float(v) for v in gp.lengthscale]}

    @classmethod
    def of(cls, source, gp, steps, gradient_tolerance=None, every_step=False):
        """The warm start at the hyperparameters of ``gp``."""
        return cls(source, cls.start_of(gp), int(steps),
                   None if gradient_tolerance is None else float(gradient_tolerance), bool(every_step))


@dataclass(frozen=True)
class Job:
    """One model of the stage: what :func:`train_job` trains, as an independent task.

    Attributes
    ----------
    name : str
        The model's directory under ``models/plants`` (``fitted_tf``, ``lodo/<d>/plant``, ``lodo/<d>/controller``).
    runs : DataFrame
        The runs it is trained on.
    source : str
        Its ARX (``paper``, ``fitted``, ``driver:<d>``, ``without:<d>``; :func:`pipeline.study.artifacts.load_arx`).
    variant : str
        The GP variant (``montecarlo.mismatch_gp``).
    all_splits : bool
        Every split of ``runs`` as training data.
    params : dict, optional
    warm : Warm, optional
        Start at another fit's hyperparameters (:func:`train_model`).
    task : {"train", "own_grid", "own_residuals"}
        ``train``: train the GP.  The own plant's GP (``models/gp/<variant>``, trained by ``train_gp``) is not
        trained again: ``own_grid`` tabulates it, ``own_residuals`` fits the AR(1) of its standardised
        residuals on the train runs (``noise.json``); both run in the pool beside the training.
    """

    name: str
    runs: pd.DataFrame
    source: str
    variant: str
    all_splits: bool
    params: dict = None
    warm: "Warm" = None
    task: str = "train"


def train_job(job):
    """Train one :class:`Job`.

    Returns the trained GP, its size estimate and, for a plant with ``montecarlo.plant_gp.form: grid``,
    its table and the table's error; for a fold's controller, the AR(1) fit of its residuals on the
    runs it was trained on.
    """
    import torch
    from threadpoolctl import threadpool_limits

    settle()   # the worker's imports out of the collector's view: trim() below scans what this task made
    name, params = job.name, job.params
    threads = torch.get_num_threads()
    # one thread per task wherever it runs (torch and the BLAS numpy calls), as in a loky worker: the same
    # numbers with any montecarlo.workers, whatever this process ran before
    torch.set_num_threads(1)
    blas = threadpool_limits(limits=1, user_api="blas")
    try:
        form = plant_gp_form(config.section(params, "montecarlo", "plant_gp"))
        if job.task == "own_grid":
            return {"grid": tabulated(load_gp(job.variant), form)}
        if job.task == "own_residuals":
            z = standardised_residuals(pd.read_parquet(config.DISCREPANCY), load_gp(job.variant))
            return {"ar1": ar1(list(z.values()))}
        frame = discrepancies(job.runs, job.source, params, job.all_splits)
        try:
            gp, est, health, evaluations = train_model(frame, job.variant, params, f"plant_models {name}",
                                                       warm=job.warm)
        except (FloatingPointError, NanError, NotPSDError) as exc:
            raise PipelineError(f"plant_models {name}: its {job.variant} GP could not be trained "
                                f"({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
        out = {"gp": gp, "estimate": est, "health": health, "evaluations": evaluations}
        if job.source.startswith("spacing:") and not job.all_splits:   # the GP on top of the spacing model
            out["holdout"] = holdout_one_step(frame, gp)
        if name.endswith("/controller"):
            out["ar1"] = ar1(list(standardised_residuals(frame, gp).values()))
        elif form["form"] == "grid":
            out["grid"] = tabulated(gp, form)
        return out
    finally:
        blas.restore_original_limits()
        torch.set_num_threads(threads)
        trim()


#: the pooled plant whose fit a driver's plant starts from (``montecarlo.mismatch_gp.warm_plants``), per family
WARM_SOURCES = {"lodo": "fitted_tf", "lodo_gap": "own_gap"}


def plant_family(name):
    """``lodo`` for ``lodo/<d>/plant``, ``lodo_gap`` for ``lodo_gap/<d>``, else ``None`` (not a driver's plant)."""
    parts = name.split("/")
    if len(parts) == 3 and parts[0] == "lodo" and parts[2] == "plant":
        return "lodo"
    return "lodo_gap" if len(parts) == 2 and parts[0] == "lodo_gap" else None


def fold_controller(name):
    """``(family, driver)`` of a fold's controller model (``lodo/<d>/controller``, ``lodo_gap/<d>/controller``:
    the fold's first driver), else ``None`` (a plant, or the pooled ``own_gap/controller``)."""
    parts = name.split("/")
    return (parts[0], parts[1]) if len(parts) == 3 and parts[2] == "controller" else None


def write_model(out, job, result, arx_data, held, params):
    """Write one trained model (a :func:`train_job` result) into the stage's staging area ``out``.

    A fold's controller is also filed under the fold's other drivers (``held``: each driver's fold).
    Returns what the summary needs of it: its ``summary`` entry and, when present, its ``holdout``
    scores, its grid's error (``grid``), its residuals' AR(1) fit (``ar1``) and, for a controller or a pooled plant,
    its hyperparameters (``start``, the warm start of the fits that follow it).
    """
    name, source = job.name, job.source
    gp, est, health = result["gp"], result["estimate"], result["health"]
    if source.startswith("spacing:"):
        model = hv_model(source, params)[2]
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


def spacing_drivers():
    """The drivers with a spacing model in ``models/spacing.json``, or ``None`` when none was identified."""
    if not config.SPACING_JSON.exists():
        return None
    data = json.loads(config.SPACING_JSON.read_text())
    return set(data["drivers"]) if data.get("fitted") else None


def check_parallel(sizes, workers, params):
    """Refuse (before training) when the ``workers`` largest models together exceed ``resources.memory_gb``."""
    from pipeline.gp import sizing

    peaks = sorted((e.peak_bytes for e in sizes.values()), reverse=True)[:max(int(workers), 1)]
    budget = sizing.budget_bytes(config.section(params, "resources", "memory_gb"))
    if sum(peaks) > budget:
        raise PipelineError(f"plant_models: the {len(peaks)} largest GPs trained at once need about "
                            f"{sizing.gib(sum(peaks)):.1f} GiB, the budget is {sizing.gib(budget):.1f} GiB; lower "
                            "montecarlo.workers or gp.exact.max_points, or raise resources.memory_gb")


def main(params):
    mc = config.section(params, "montecarlo")
    variants = {**mc["mismatch_gp"], **{k: resolve_gp(mc["mismatch_gp"][k], f"montecarlo.mismatch_gp.{k}")
                                        for k in ("plant", "controller")}}
    runs = pd.read_parquet(config.RUNS)
    arx_data = json.loads(config.ARX_JSON.read_text())
    drivers = sorted(runs.driver.unique())
    jobs = [Job("fitted_tf", runs, "fitted", variants["plant"], False)]
    held = {}   # the controller facing driver d never saw the drivers held out with d (d alone, or d's k-fold)
    if len(drivers) > 1:
        for d in drivers:
            held[d] = arx_data["leave_one_driver_out"][d].get("held_out", [d])
            jobs.append(Job(f"lodo/{d}/plant", runs[runs.driver == d], f"driver:{d}", variants["plant"], True))
            if held[d][0] == d:   # one controller per fold, trained once and filed under each of its drivers
                jobs.append(Job(f"lodo/{d}/controller", runs[~runs.driver.isin(held[d])], f"without:{d}",
                                variants["controller"], True))
    gap_drivers = spacing_drivers()
    gap_pooled_folds = set()
    used = {p.get("model") for p in mc["plants"].values()}   # the gap plants are trained when a plant uses them
    used |= {population_drivers(p) for p in mc["plants"].values() if p.get("model") == "population"}
    if gap_drivers is not None:   # humans who answer the gap: the pooled spacing model and each driver's
        placed = with_positions(runs)[0]   # (a run without positions has no gap to answer)
        if "lodo_gap" in used and len(drivers) > 1:
            # a fold of drivers without positions has no spacing fit of its own, and no spacing model ever saw
            # them: its gap-predicting controller is the pooled one (own_gap/controller)
            gap_pooled_folds = unseen_folds(held, gap_drivers)
        if "own_gap" in used:
            jobs.append(Job("own_gap", placed, "spacing:pooled", variants["plant"], False))
        if "own_gap" in used or gap_pooled_folds:
            jobs.append(Job("own_gap/controller", placed, "spacing:pooled", variants["controller"], False))
        if "lodo_gap" in used and len(drivers) > 1:
            jobs += [Job(f"lodo_gap/{d}", placed[placed.driver == d], f"spacing:driver:{d}", variants["plant"], True)
                     for d in drivers if d in gap_drivers]
            jobs += [Job(f"lodo_gap/{d}/controller", placed[~placed.driver.isin(held[d])], f"spacing:without:{d}",
                         variants["controller"], True) for d in drivers if d in gap_drivers and held[d][0] == d]
    summary = {"drivers": drivers, "models": {}, "grids": {}}
    metrics = {}
    residuals = {"lodo": {}}
    form = plant_gp_form(config.section(params, "montecarlo", "plant_gp"))
    # every model sized (and refused) before the first is trained, from its training rows alone: the rows do not
    # depend on the model, so no free run is simulated here; each task builds its model's table once
    sizes = {j.name: planned(j.variant, discrepancies(j.runs, None, params, j.all_splits),
                             config.section(params, "gp", j.variant), config.section(params, "resources", "memory_gb"),
                             params["seed"], f"plant_models {j.name}", timed=False,
                             level=None)[3]
             for j in jobs}
    largest = max(sizes, key=lambda k: sizes[k].peak_bytes)
    workers = int(mc.get("workers", 1))
    check_parallel(sizes, workers, params)
    log.info("plant_models: %d GPs on %d worker(s); the largest, %s: %s", len(sizes), workers, largest,
             sizes[largest].line())
    # the largest first, so that the long ones do not end the stage alone on one worker
    order = sorted(range(len(jobs)), key=lambda k: -sizes[jobs[k].name].n)
    # k-fold controllers (many drivers) hold 90 % of the data of the study's controller GP of their model: they
    # start at its hyperparameters and take mismatch_gp.kfold_iterations steps.  A velocity-only fold starts at
    # models/gp/<controller>; a gap-answering fold at own_gap/controller, trained first (then the folds)
    steps = variants.get("kfold_iterations")
    kfold = bool(steps) and any(len(h) > 1 for h in held.values())

    def fold_of(job, family):
        fold = fold_controller(job.name)
        return kfold and fold is not None and fold[0] == family and len(held[fold[1]]) > 1

    names = {j.name for j in jobs}
    # the jobs that start from a model trained here first: its Warm, whose start is filled in once that model is done
    after = {}
    if variants.get("warm_plants"):   # a driver's plant is a fold of the pooled plant of its model
        gtol = variants.get("gradient_tolerance")
        for j in jobs:
            family = plant_family(j.name)
            if family in WARM_SOURCES and WARM_SOURCES[family] in names:
                after[j.name] = Warm(WARM_SOURCES[family], None, config.section(params, "gp", j.variant)["iterations"],
                                     gtol)
    for j in jobs:
        if "own_gap/controller" in names and fold_of(j, "lodo_gap"):
            after[j.name] = Warm("own_gap/controller", None, int(steps), every_step=True)
    stored = Warm.of(f"models/gp/{variants['controller']}", load_gp(variants["controller"]), int(steps),
                     every_step=True) \
        if kfold else None
    plant_gp = resolve_gp(config.section(params, "mpc", "plant_gp"), "mpc.plant_gp")
    source = config.section(params, "hv_model", "arx_source")
    # the own plant's GP is models/gp/<plant_gp>, trained once by train_gp: its residual fit (the longest of the
    # two on many drivers) and its table run on the pool beside the models trained here
    own = [Job("own", None, source, plant_gp, False, params=params, task="own_residuals")]
    if form["form"] == "grid":
        own.append(Job("own", None, source, plant_gp, False, params=params, task="own_grid"))
    # first the fits others start from, then (on the same pool, while they train) the own tasks and every job that
    # starts from nothing trained here; then the jobs that start from a fit of the first phase
    sources = {w.source for w in after.values()}
    first = [replace(jobs[k], params=params) for k in order if jobs[k].name in sources] + own + [
        replace(jobs[k], params=params, warm=stored if fold_of(jobs[k], "lodo") else None) for k in order
        if jobs[k].name not in sources and jobs[k].name not in after]
    then = [replace(jobs[k], params=params) for k in order if jobs[k].name in after]
    settle()   # what lives through the stage out of the collector's view: trim() after each model is cheap
    with Staged() as out:
        done = {}   # name -> what the summary needs; each model's files are written as it arrives
        mine = {}   # the own plant's residual fit and table
        with progress(total=len(jobs), desc="plant models", unit="model") as bar:
            for phase in ("first", "then"):
                tasks = first if phase == "first" else [   # every job of the second phase starts from a first one
                    replace(t, warm=replace(after[t.name], start=done[after[t.name].source]["start"])) for t in then]
                if not tasks:
                    continue
                for n, result in map_unordered(train_job, tasks, workers, mc.get("backend", "loky"),
                                               mc.get("scheduler")):
                    if tasks[n].task != "train":
                        mine[tasks[n].task] = result
                        continue
                    done[tasks[n].name] = write_model(out, tasks[n], result, arx_data, held, params)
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
        entry = arx_entry(arx_data, source)
        out.json(PLANTS / "own" / "arx.json", {"source": source, "c": entry["c"], "b": entry["b"], "tf": entry["tf"],
                                              "gp_dir": str(config.GP_MODELS / plant_gp)})
        if form["form"] == "grid":
            grid, err = mine["own_grid"]["grid"]
            grid.save(out.path(PLANTS / "own" / "grid.npz"))
            summary["grids"]["own"] = err.to_dict()
        summary["grids"] = dict(sorted(summary["grids"].items()))
        disc = pd.read_parquet(config.DISCREPANCY)
        rho = mine["own_residuals"]["ar1"]["rho"]
        summary["correlation"] = {"estimated": rho, "of": f"models/gp/{plant_gp}",
                                  "method": "lag-1 autocorrelation of standardised one-step residuals, train runs"}
        # the controllers' residual model: their own GP on the data it was trained on, pooled and per driver
        ctrl_gp_name = resolve_gp(config.section(params, "mpc", "controller_gp"), "mpc.controller_gp")
        z = standardised_residuals(disc, load_gp(ctrl_gp_name))
        driver_of = dict(runs.groupby("run_id").driver.first())
        residuals.update({"of": f"models/gp/{ctrl_gp_name}", "pooled": ar1(list(z.values())),
                          "drivers": {d: ar1([v for r, v in z.items() if driver_of[r] == d])
                                      for d in drivers if any(driver_of[r] == d for r in z)},
                          "method": "AR(1) fit of the standardised one-step residuals (pipeline/gp/residuals.py)"})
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
