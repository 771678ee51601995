"""Which GP the ``plant_models`` stage trains for which plant and fold, and in what order: a plan, without torch.

The stage's models (docs in :mod:`pipeline.stages.plant_models`) are :class:`Job` records: a name under
``models/plants``, the runs, the HV model it sits on, its :class:`~pipeline.gp.settings.GPVariant` and where it
starts (:class:`Warm`).  :func:`plan_jobs` lists them from the runs, ``models/arx.json``'s folds and the drivers
with a spacing model; :func:`phases` orders them into the two rounds of the pool: first the fits that others
start from (and every job that starts from nothing trained here), then the jobs warm-started at a fit of the
first round.  Nothing here reads a file or trains.
"""

from dataclasses import dataclass, field, replace

import pandas as pd

from pipeline.gp.settings import GPVariant
from pipeline.study.artifacts import plant_gp_form, resolve_gp
from pipeline.study.groups import unseen_folds
from pipeline.study.plant_entry import entries
from pipeline.study.spacing import with_positions

#: the pooled plant whose fit a driver's plant starts from (``montecarlo.mismatch_gp.warm_plants``), per family
WARM_SOURCES = {"lodo": "fitted_tf", "lodo_gap": "own_gap"}


@dataclass(frozen=True)
class Training:
    """What every task of the stage needs beside its GP: the seed, the discrepancy rows (``gp_data``), a spacing
    model's discretisation (``sample_time``, ``discretise.pade_order``) and the plants' table (``montecarlo.plant_gp``)."""

    seed: int
    sample_time: float
    pade_order: int
    subsample: int
    offset: int
    form: object          # pipeline.study.artifacts.PlantGP

    @classmethod
    def from_params(cls, params):
        from pipeline.common import config

        return cls(seed=params["seed"], sample_time=params["sample_time"],
                   pade_order=config.section(params, "discretise", "pade_order"),
                   subsample=config.section(params, "gp_data", "subsample"),
                   offset=config.section(params, "gp_data", "offset"),
                   form=plant_gp_form(config.section(params, "montecarlo", "plant_gp")))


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

    def settings(self, gp):
        """The variant ``gp`` started here (:meth:`pipeline.gp.settings.GPVariant.warm_started`)."""
        return gp.warm_started(self.start, self.steps, self.gradient_tolerance, self.every_step)


@dataclass(frozen=True)
class Job:
    """One model of the stage: what :func:`pipeline.study.gp_training.train_job` trains, as an independent task.

    Attributes
    ----------
    name : str
        The model's directory under ``models/plants`` (``fitted_tf``, ``lodo/<d>/plant``, ``lodo/<d>/controller``).
    runs : DataFrame
        The runs it is trained on.
    source : str
        Its ARX (``paper``, ``fitted``, ``driver:<d>``, ``without:<d>``; :func:`pipeline.study.artifacts.load_arx`)
        or spacing model (``spacing:...``).
    gp : GPVariant
        The GP variant (``montecarlo.mismatch_gp``) and its settings.
    all_splits : bool
        Every split of ``runs`` as training data.
    training : Training, optional
    warm : Warm, optional
        Start at another fit's hyperparameters.
    task : {"train", "own_grid", "own_residuals"}
        ``train``: train the GP.  The own plant's GP (``models/gp/<variant>``, trained by ``train_gp``) is not
        trained again: ``own_grid`` tabulates it, ``own_residuals`` fits the AR(1) of its standardised
        residuals on the train runs (``noise.json``); both run in the pool beside the training.
    """

    name: str
    runs: pd.DataFrame
    source: str
    gp: GPVariant
    all_splits: bool
    training: Training = None
    warm: Warm = None
    task: str = "train"

    @property
    def variant(self):
        return self.gp.name


@dataclass(frozen=True)
class PlantModels:
    """The ``plant_models`` stage's settings: ``montecarlo.mismatch_gp`` (variants resolved), the Monte-Carlo
    plants (which decide whether the gap-answering models are trained), the pool, the own plant's GP and ARX, the
    controllers' GP, the memory budget and each variant's :class:`~pipeline.gp.settings.GPVariant`."""

    plant: str
    controller: str
    kfold_iterations: int
    warm_plants: bool
    gradient_tolerance: float
    plants: dict          # name -> pipeline.study.plant_entry.PlantEntry
    workers: int
    backend: str
    scheduler: object
    plant_gp: str
    controller_gp: str
    arx_source: str
    memory_gb: object = "auto"
    variants: dict = field(default_factory=dict)
    training: Training = None

    @classmethod
    def from_params(cls, params):
        from pipeline.common import config

        mc = config.section(params, "montecarlo")
        mismatch = mc["mismatch_gp"]
        names = {k: resolve_gp(mismatch[k], f"montecarlo.mismatch_gp.{k}") for k in ("plant", "controller")}
        plant_gp = resolve_gp(config.section(params, "mpc", "plant_gp"), "mpc.plant_gp")
        return cls(**names, kfold_iterations=mismatch.get("kfold_iterations"),
                   warm_plants=bool(mismatch.get("warm_plants")), gradient_tolerance=mismatch.get("gradient_tolerance"),
                   plants=entries(mc["plants"]), workers=int(mc.get("workers", 1)), backend=mc.get("backend", "loky"),
                   scheduler=mc.get("scheduler"), plant_gp=plant_gp,
                   controller_gp=resolve_gp(config.section(params, "mpc", "controller_gp"), "mpc.controller_gp"),
                   arx_source=config.section(params, "hv_model", "arx_source"),
                   memory_gb=config.section(params, "resources", "memory_gb"),
                   variants={v: GPVariant.from_params(params, v) for v in set(names.values())},
                   training=Training.from_params(params))

    @property
    def used(self):
        """The model families the Monte-Carlo plants use (``own_gap`` and ``lodo_gap`` are trained only then), with
        the ones a ``population`` plant draws its drivers from."""
        used = {p.model for p in self.plants.values()}
        return used | {p.population_drivers for p in self.plants.values() if p.model == "population"}

    def own_jobs(self):
        """The own plant's tasks: its GP (``models/gp/<plant_gp>``, trained by ``train_gp``: loaded, not trained
        here) gets its residual fit and, for a ``grid`` plant GP, its table, on the pool beside the training."""
        gp = GPVariant(name=self.plant_gp)
        tasks = ["own_residuals"] + (["own_grid"] if self.training.form.form == "grid" else [])
        return [Job("own", None, self.arx_source, gp, False, training=self.training, task=t) for t in tasks]


@dataclass(frozen=True)
class Plan:
    """The stage's jobs (in the order the summary lists them), each driver's fold (``held``: the drivers held out
    with it, itself first), the folds that face the pooled gap-predicting controller, the warm starts to fill in
    from a first-round fit (``after``) and whether the fold controllers are k-fold ones."""

    jobs: list
    held: dict
    gap_pooled_folds: set
    after: dict
    kfold: bool


def plan_jobs(runs, arx_data, gap_drivers, used, s):
    """The :class:`Plan` of the stage on ``runs`` with ``models/arx.json`` ``arx_data``, the drivers with a spacing
    model ``gap_drivers`` (``None``: none identified), the model families the Monte-Carlo plants use (``used``:
    ``own_gap`` and ``lodo_gap`` are trained only when a plant uses them) and the settings ``s``
    (:class:`PlantModels`)."""
    plant, controller = s.variants[s.plant], s.variants[s.controller]
    drivers = sorted(runs.driver.unique())
    jobs = [Job("fitted_tf", runs, "fitted", plant, False)]
    held = {}   # the controller facing driver d never saw the drivers held out with d (d alone, or d's k-fold)
    if len(drivers) > 1:
        for d in drivers:
            held[d] = arx_data["leave_one_driver_out"][d].get("held_out", [d])
            jobs.append(Job(f"lodo/{d}/plant", runs[runs.driver == d], f"driver:{d}", plant, True))
            if held[d][0] == d:   # one controller per fold, trained once and filed under each of its drivers
                jobs.append(Job(f"lodo/{d}/controller", runs[~runs.driver.isin(held[d])], f"without:{d}",
                                controller, True))
    gap_pooled_folds = set()
    if gap_drivers is not None:   # humans who answer the gap: the pooled spacing model and each driver's
        placed = with_positions(runs)[0]   # (a run without positions has no gap to answer)
        if "lodo_gap" in used and len(drivers) > 1:
            # a fold of drivers without positions has no spacing fit of its own, and no spacing model ever saw
            # them: its gap-predicting controller is the pooled one (own_gap/controller)
            gap_pooled_folds = unseen_folds(held, gap_drivers)
        if "own_gap" in used:
            jobs.append(Job("own_gap", placed, "spacing:pooled", plant, False))
        if "own_gap" in used or gap_pooled_folds:
            jobs.append(Job("own_gap/controller", placed, "spacing:pooled", controller, False))
        if "lodo_gap" in used and len(drivers) > 1:
            jobs += [Job(f"lodo_gap/{d}", placed[placed.driver == d], f"spacing:driver:{d}", plant, True)
                     for d in drivers if d in gap_drivers]
            jobs += [Job(f"lodo_gap/{d}/controller", placed[~placed.driver.isin(held[d])], f"spacing:without:{d}",
                         controller, True) for d in drivers if d in gap_drivers and held[d][0] == d]
    # k-fold controllers (many drivers) hold 90 % of the data of the study's controller GP of their model: they
    # start at its hyperparameters and take mismatch_gp.kfold_iterations steps.  A velocity-only fold starts at
    # models/gp/<controller>; a gap-answering fold at own_gap/controller, trained first (then the folds)
    steps = s.kfold_iterations
    kfold = bool(steps) and any(len(h) > 1 for h in held.values())
    names = {j.name for j in jobs}
    # the jobs that start from a model trained here first: its Warm, whose start is filled in once that model is done
    after = {}
    if s.warm_plants:   # a driver's plant is a fold of the pooled plant of its model
        for j in jobs:
            family = plant_family(j.name)
            if family in WARM_SOURCES and WARM_SOURCES[family] in names:
                after[j.name] = Warm(WARM_SOURCES[family], None, j.gp.iterations, s.gradient_tolerance)
    plan = Plan(jobs, held, gap_pooled_folds, after, kfold)
    for j in jobs:
        if "own_gap/controller" in names and is_fold(plan, j, "lodo_gap"):
            after[j.name] = Warm("own_gap/controller", None, int(steps), every_step=True)
    return plan


def is_fold(plan, job, family):
    """Is ``job`` a k-fold controller of ``family`` (``lodo`` or ``lodo_gap``)?"""
    fold = fold_controller(job.name)
    return plan.kfold and fold is not None and fold[0] == family and len(plan.held[fold[1]]) > 1


def phases(plan, sizes, stored, own, training):
    """The two rounds of tasks: ``(first, then)``.

    The largest first in each (``sizes``: each job's :class:`pipeline.gp.sizing.Estimate`), so that the long ones
    do not end the stage alone on one worker.  First the fits others start from, then (on the same pool, while
    they train) the own plant's tasks ``own`` and every job that starts from nothing trained here, the velocity-only
    k-fold controllers at ``stored`` (``models/gp/<controller>``'s :class:`Warm`); then the jobs that start from a
    fit of the first round (their :class:`Warm` filled in by the stage)."""
    jobs = plan.jobs
    order = sorted(range(len(jobs)), key=lambda k: -sizes[jobs[k].name].n)
    sources = {w.source for w in plan.after.values()}
    first = [replace(jobs[k], training=training) for k in order if jobs[k].name in sources] + own + [
        replace(jobs[k], training=training, warm=stored if is_fold(plan, jobs[k], "lodo") else None) for k in order
        if jobs[k].name not in sources and jobs[k].name not in plan.after]
    then = [replace(jobs[k], training=training) for k in order if jobs[k].name in plan.after]
    return first, then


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
