"""Monte-Carlo rollouts as tasks: a chunk of one configuration with everything a worker needs.

A :class:`Task` is a chunk of rollout indices of one scenario x plant x
controller (x fold) with everything a worker needs (settings, where the
models are); :func:`run_task` runs the chunk in lockstep
(:func:`pipeline.montecarlo.rollouts.rollouts`) and returns its rows and gap
traces.  A rollout's numbers depend only on (seed, scenario, plant, index):
not on the chunk, the worker or the backend (``tests/test_distribute.py``
runs the same rollouts in this process, in loky workers and on a Dask
``LocalCluster`` and compares them bit for bit).

Where the tasks run is :mod:`pipeline.montecarlo.backends`; how their results are
gathered, :mod:`pipeline.montecarlo.collector`.
"""

import dataclasses
import logging
import os
import resource
import time

import numpy as np

from pipeline.gp.grid import GriddedGP
from pipeline.gp.portable import PortableGP
from pipeline.montecarlo import mixed, plants
from pipeline.montecarlo.rollouts import rollout_rng, rollouts
from pipeline.mpc.engine import make_controller
from pipeline.mpc.plant import PlantOptions

log = logging.getLogger(__name__)

# per-process caches: a worker loads each GP and builds each controller once
_GPS, _CONTROLLERS = {}, {}


@dataclasses.dataclass(frozen=True)
class Task:
    """A chunk of rollouts of one scenario x plant x controller (x fold): everything a worker needs."""

    scenario: str
    plant: str
    controller: str
    settings: object
    controller_model: object        # pipeline.montecarlo.plants.HVModel
    plant_model: object
    segments: tuple
    duration: float
    spacing: float
    exclude_start: float
    correlation: float
    include_noise: bool
    seed: int
    indices: tuple
    fold: str = None
    plant_options: object = PlantOptions()
    label: str = None               # the configuration's name in the results when not the controller kind
    calibrate: bool = False         # also count how the predicted HV positions met the realised ones
    # several drivers in one batch (the folds of one controller, k-fold): each rollout's (fold, plant model),
    # aligned with ``indices``; None: every rollout is ``fold`` with ``plant_model``
    mixed: tuple = None

    @property
    def name(self):
        return self.label or self.controller

    @property
    def rollout_plants(self):
        """Each rollout's plant model (:class:`pipeline.montecarlo.plants.HVModel`), aligned with ``indices``."""
        return tuple(m for _, m in self.mixed) if self.mixed else (self.plant_model,) * len(self.indices)

    @property
    def rollout_folds(self):
        """Each rollout's fold (the driver it meets, or ``None``), aligned with ``indices``."""
        return tuple(f for f, _ in self.mixed) if self.mixed else (self.fold,) * len(self.indices)

    @property
    def config(self):
        """The configuration the rollouts belong to: ``(scenario, plant, name, p_def)``."""
        return (self.scenario, self.plant, self.name, float(self.settings.p_def))


@dataclasses.dataclass
class TaskResult:
    indices: np.ndarray
    summary: dict
    gaps: np.ndarray       # (len(indices), steps), float32
    seconds: float
    maxrss_kb: int
    pid: int
    calibration: np.ndarray = None   # (3, N) counts (pipeline.mpc.loop_metrics.calibration) with Task.calibrate


def gp_kept(model, grid=True):
    """What a worker keeps of ``model``'s GP: ``(grid path or None, whether it loads the GP itself)``.

    The grid alone when there is one wide enough to predict the prior off it (no ``N x N`` factor);
    a narrow grid and the GP for off the grid; the GP alone without a grid (or for a controller).
    """
    if grid and model.grid:
        return model.grid, GriddedGP.needs_gp(model.grid)
    return None, True


def gp_key(model, grid=True):
    """What identifies a GP a worker keeps: its directory and, for a plant, its grid."""
    return model.gp_dir, model.grid if grid else None


def _gp(model, grid=True):
    """The model's GP as a worker keeps it (:func:`gp_kept`), loaded once per process (``None`` without one)."""
    if model.gp_dir is None:
        return None
    key = gp_key(model, grid)
    if key not in _GPS:
        table, with_gp = gp_kept(model, grid)
        exact = PortableGP.load(model.gp_dir) if with_gp else None
        _GPS[key] = GriddedGP.load(table, gp=exact) if table else exact
    return _GPS[key]


def run_task(task):
    """Run a task's rollouts in lockstep; a :class:`TaskResult`.  Same numbers in any process."""
    t0 = time.perf_counter()
    key = (task.controller, task.settings, task.controller_model)
    if key not in _CONTROLLERS:
        m = task.controller_model
        _CONTROLLERS[key] = make_controller(task.controller, task.settings, arx=m.arx(),
                                            gp=_gp(m, grid=False) if task.controller == "gp" else None,
                                            spacing=m.spacing())
    arx, gp, spacing, follower = mixed.humans(task.rollout_plants, _gp)
    rngs = [rollout_rng(task.seed, task.scenario, task.plant, i) for i in task.indices]
    out = rollouts(_CONTROLLERS[key], arx, gp, task.settings, [list(s) for s in task.segments],
                   task.duration, task.spacing, rngs, task.correlation, task.include_noise, task.exclude_start,
                   task.plant_options, task.calibrate, gap_response=spacing, follower=follower)
    return TaskResult(np.asarray(task.indices), out[0], out[1].astype(np.float32), time.perf_counter() - t0,
                      resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, os.getpid(),
                      out[2] if task.calibrate else None)


def chunked(indices, chunk):
    """``indices`` in consecutive chunks of at most ``chunk``."""
    return [tuple(indices[i:i + chunk]) for i in range(0, len(indices), chunk)]


def make_tasks(mc, scenario, plant_name, controller, count, p_def=None, chunk=None, profile=None, label=None,
               calibrate=False, hv_speed_limit=plants.KEEP, **overrides):
    """The :class:`Task` chunks of ``count`` rollouts of one configuration.

    Parameters
    ----------
    mc : pipeline.montecarlo.settings.MonteCarlo
        The Monte-Carlo and closed-loop settings.
    scenario, plant_name, controller : str
        A scenario of ``mpc.scenarios``, a plant of ``montecarlo.plants``, a controller kind or variant.
    count : int
        Rollouts of the configuration.
    p_def, profile, **overrides
        The controller's settings (:meth:`pipeline.study.control.ClosedLoop.settings`; profile default
        ``mpc.profile``) and the plant's conventions.
    chunk : int, optional
        Rollouts per task (default ``montecarlo.chunk``).
    label : str, optional
        The configuration's name in the results (default: the controller).
    calibrate : bool
        Also count how the predicted HV positions met the realised ones.
    hv_speed_limit : float or None, optional
        The plant HV's speed limit instead of ``montecarlo.hv_speed_limit`` (``None``: no limit).

    Under ``leave_one_driver_out`` rollout ``i`` is driver ``i mod n_drivers`` (that fold's models); under
    ``population`` the driver drawn for it (:func:`pipeline.montecarlo.plants.population_draws`).  A variant
    with ``spacing_prediction`` gets the fold's gap-predicting model (:func:`pipeline.montecarlo.plants.gap_controller`).
    Drivers that face the same controller with the same settings (a k-fold's) share tasks: their rollouts are
    chunked together, each with its own plant (``Task.mixed``, :mod:`pipeline.montecarlo.mixed`), so that a
    task is a batch of ``chunk`` rollouts, not of the one or two that a driver has.
    """
    cl = mc.closed_loop
    plant = mc.plant(plant_name)
    if p_def is not None:
        overrides["p_def"] = float(p_def)
    options = dataclasses.replace(cl.plant_options(profile), v_max=plants.hv_speed_limit(mc, hv_speed_limit))
    folds = plants.plant_folds(mc, plant)
    segments = tuple(tuple(x) for x in cl.segments(scenario))
    tasks = []
    draws = plants.population_draws(mc.seed, count, len(folds)) if plant.model in plants.DRAWN else None
    correlation = plants.plant_correlation(plant)
    # the car_following stage's drivers face its controllers (no leave-out fold), with its residuals' rho
    exported = plant.model in plants.CAR_FOLLOWING_KINDS
    residuals = plants.car_following_export()["residuals"] if exported else None
    gap_model = plants.car_following_controller(gap=True) if exported else None
    groups = {}   # (kind, settings, controller model) -> [(rollout, fold, plant model)], in the folds' order
    for f, (fold, cm, pm) in enumerate(folds):
        kind, variant = cl.variant(controller, None if exported else fold, residuals=residuals)
        if variant.pop("spacing_prediction", False):   # the controller's human answers the gap too
            cm = gap_model if exported else plants.gap_controller(fold)
        s = cl.settings(kind=kind, profile=profile, **{**variant, **overrides})
        groups.setdefault((kind, s, cm), []).extend(
            (i, fold, pm) for i in range(count) if (i % len(folds) if draws is None else draws[i]) == f)
    for (kind, s, cm), members in groups.items():
        members.sort(key=lambda x: x[0])
        for part in chunked(members, chunk or mc.chunk):
            alone = len({(fold, pm) for _, fold, pm in part}) == 1
            tasks.append(Task(scenario, plant_name, kind, s, cm, part[0][2], segments, cl.duration,
                              cl.initial_spacing, cl.exclude_start, correlation, mc.include_noise,
                              mc.seed, tuple(i for i, _, _ in part), part[0][1], options,
                              label or (controller if controller != kind else None), calibrate,
                              None if alone else tuple((fold, pm) for _, fold, pm in part)))
    return tasks
