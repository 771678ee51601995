"""The Monte-Carlo plants' HV models: which ARX and GP a rollout's human follows, per plant and fold.

A ``montecarlo.plants`` entry names a model kind (``own``: the controller's ARX with its GP;
``fitted_tf`` and ``leave_one_driver_out``: written by the ``plant_models`` stage to ``models/plants/``;
``own_gap`` and ``lodo_gap``: humans who answer the gap, the pooled and each driver's spacing model
of ``identify_spacing`` with a GP trained on that model's discrepancies, against the velocity-only
controllers of ``own`` and ``leave_one_driver_out``; ``population``: each rollout draws a driver at random,
:func:`population_draws`, and meets that driver's own fitted model, ``lodo_gap`` or ``lodo``, against the
controller of the fold that held the driver out; ``car_following``: each rollout draws one of the drivers the
``car_following`` stage fitted from their recorded runs (``drivers: population``, those whose fit stopped on no
bound, or ``tail``, the population's shortest-headway tail); ``car_following_idm``: that stage's calibrated IDM, a
deterministic human; both against controllers that predict the human with the models that stage identified on the
same drivers' recorded runs, :func:`car_following_folds`)
and an AR(1) correlation of the human's deviation; :func:`plant_folds` turns it into
``(fold, controller model, plant model)`` triples that a worker loads by path (:class:`HVModel`).
"""

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from pipeline.common import config
from pipeline.common.errors import PipelineError
from pipeline.hv.arx import ARX
from pipeline.hv.spacing import DiscreteHuman
from pipeline.montecarlo.settings import speed_limit
from pipeline.study.artifacts import PLANTS, resolve_gp
from pipeline.study.plant_entry import MODEL_KINDS

#: kinds whose rollouts each draw a driver (:func:`population_draws`)
DRAWN = ("population", "car_following")
#: kinds of the car_following stage's export (``models/car_following_plants/``): its plants and its controllers
CAR_FOLLOWING_KINDS = ("car_following", "car_following_idm")
#: a car_following plant's drivers: the flags of ``models/car_following_plants/drivers.json``
CAR_FOLLOWING_DRIVERS = ("population", "tail")
#: a population plant's human, per driver: the gap-answering fit (default) or the velocity-only one
POPULATION_DRIVERS = {"lodo_gap": "lodo_gap/{}", "lodo": "lodo/{}/plant"}
#: the random stream of a population plant's driver draws (apart from the rollouts' deviation streams)
POPULATION_STREAM = 8191


KEEP = object()   # "use the settings' value" where None has a meaning of its own


def hv_speed_limit(mc, limit=KEEP):
    """The plant HV's speed limit in m/s: ``mc.hv_speed_limit``, or ``limit`` (a params value; ``None``: inf)."""
    return mc.hv_speed_limit if limit is KEEP else speed_limit(limit)


@dataclass(frozen=True)
class HVModel:
    """Where a worker finds an HV model: eq. (3) coefficients, a GP directory and, optionally, the GP's grid."""

    name: str
    c: tuple
    b: tuple
    gp_dir: str = None
    grid: str = None
    s: tuple = None       # the spacing input of a human who answers the gap (pipeline/hv/spacing.py)
    g0: float = None
    h: float = None
    follower: tuple = None   # a car-following human instead of eq. (3): (model name, parameters), pipeline/hv/carfollowing.py

    def arx(self):
        return ARX(c=np.array(self.c), b=np.array(self.b))

    def spacing(self):
        """The plant HV's spacing model (:class:`pipeline.hv.spacing.DiscreteHuman`), or ``None`` (eq. 13)."""
        return None if self.s is None else DiscreteHuman(self.arx(), self.s, self.g0, self.h)

    def car_following(self):
        """The plant HV's car-following model (:mod:`pipeline.hv.carfollowing`), or ``None`` (eq. 3)."""
        if self.follower is None:
            return None
        from pipeline.hv import carfollowing as cf

        name, values = self.follower
        return cf.MODELS[name](*values)


def _model(name, arx_dict, gp_dir, grid=None):
    sp = {"s": tuple(map(float, arx_dict["s"])), "g0": float(arx_dict["g0"]), "h": float(arx_dict["h"])} \
        if "s" in arx_dict else {}
    return HVModel(name, tuple(map(float, arx_dict["c"])), tuple(map(float, arx_dict["b"])),
                   None if gp_dir is None else str(Path(gp_dir).resolve()),
                   None if grid is None else str(Path(grid).resolve()), **sp)


def _stored(name, form):
    d = PLANTS / name
    if not (d / "arx.json").exists():
        raise PipelineError(f"{d}: missing plant model; run `dvc repro plant_models` first")
    grid = d / "grid.npz" if form == "grid" else None
    if grid is not None and not grid.exists():
        raise PipelineError(f"{grid}: missing; run `dvc repro plant_models` (montecarlo.plant_gp.form: grid)")
    gp_dir = Path(json.loads((d / "arx.json").read_text()).get("gp_dir", d))
    return _model(name, json.loads((d / "arx.json").read_text()), gp_dir, grid)


@lru_cache(maxsize=4)
def _same_as(path, mtime_ns):
    """``{model: the model it is a copy of}`` of ``plant_models``' summary (read once per version of the file)."""
    models = json.loads(Path(path).read_text())["models"]
    return {k: v["same_as"] for k, v in models.items() if "same_as" in v}


def _resolved(name):
    """The stored model a fold's controller ``name`` is (``same_as`` in ``summary.json``): a k-fold's drivers share
    one (``plant_models`` files it under each of them), and a fold no spacing model saw faces the pooled one."""
    summary = PLANTS / "summary.json"
    if summary.exists():
        name = _same_as(str(summary.resolve()), summary.stat().st_mtime_ns).get(name, name)
    return name


def _controller(name):
    """A fold's stored controller model (:func:`_resolved`), so that folds that share one share it in the workers
    and in the tasks."""
    return _stored(_resolved(name), "exact")


def plant_folds(mc, plant):
    """``[(fold, controller_model, plant_model)]`` of one ``montecarlo.plants`` entry (``mc``: MonteCarlo, ``plant``: a
    :class:`pipeline.study.plant_entry.PlantEntry`)."""
    kind = plant.model
    if kind in CAR_FOLLOWING_KINDS:   # their own controllers: no models/plants, no study ARX
        return car_following_folds(plant)
    form = mc.plant_gp.form
    arx = mc.closed_loop.arx().to_dict()
    own_ctrl = _model("own", arx, config.GP_MODELS / resolve_gp(mc.closed_loop.controller_gp))
    if kind == "own":
        return [(None, own_ctrl, _stored("own", form))]
    if kind == "fitted_tf":
        return [(None, own_ctrl, _stored("fitted_tf", form))]
    if kind == "leave_one_driver_out":
        drivers = json.loads((PLANTS / "summary.json").read_text())["drivers"]
        if len(drivers) < 2:
            raise PipelineError("montecarlo: leave_one_driver_out needs two drivers or more; the dataset has "
                                f"{len(drivers)} (remove the plant from montecarlo.plants)")
        return [(d, _controller(f"lodo/{d}/controller"), _stored(f"lodo/{d}/plant", form)) for d in drivers]
    if kind == "own_gap":
        return [(None, own_ctrl, _stored("own_gap", form))]
    if kind == "lodo_gap":
        drivers = json.loads((PLANTS / "summary.json").read_text())["drivers"]
        gap_drivers = [d for d in drivers if (PLANTS / f"lodo_gap/{d}" / "arx.json").exists()]
        if len(drivers) < 2 or not gap_drivers:
            raise PipelineError("montecarlo: lodo_gap needs two drivers or more with positions (identify_spacing); "
                                "remove the plant from montecarlo.plants")
        return [(d, _controller(f"lodo/{d}/controller"), _stored(f"lodo_gap/{d}", form)) for d in gap_drivers]
    if kind == "population":
        family = plant.population_drivers
        if family not in POPULATION_DRIVERS:
            raise PipelineError(f"params.yaml: montecarlo population plant drivers = {family!r}; use one of "
                                f"{', '.join(POPULATION_DRIVERS)}")
        drivers = json.loads((PLANTS / "summary.json").read_text())["drivers"]
        path = POPULATION_DRIVERS[family]
        usable = [d for d in drivers if (PLANTS / path.format(d) / "arx.json").exists()]
        if len(drivers) < 2 or not usable:
            raise PipelineError(f"montecarlo: a population plant needs two drivers or more with {family} models "
                                "(plant_models); remove it from montecarlo.plants")
        return [(d, _controller(f"lodo/{d}/controller"), _stored(path.format(d), form)) for d in usable]
    raise PipelineError(f"params.yaml: montecarlo plant model {kind!r}; use one of {', '.join(MODEL_KINDS)}")


@lru_cache(maxsize=4)
def _exported(path, mtime_ns):
    """``drivers.json`` of the car_following export (read once per version of the file, as :func:`_same_as`)."""
    return json.loads(Path(path).read_text())


def car_following_export():
    """``models/car_following_plants/drivers.json`` (written by the ``car_following`` stage), checked; read once
    per version of the file (the callers only read it)."""
    path = config.CAR_FOLLOWING_PLANTS / "drivers.json"
    if not path.exists():
        raise PipelineError(f"{path}: missing; run `dvc repro car_following` (a dataset of car-following pairs)")
    exported = _exported(str(path.resolve()), path.stat().st_mtime_ns)
    if not exported["drivers"]:
        raise PipelineError(f"{path}: no drivers (the dataset has no train and test pairs with positions); remove "
                            "the car_following plants from montecarlo.plants")
    return exported


def car_following_controller(gap=False):
    """The controllers' model of a car_following plant: eq. (1) velocity only with its GP, or (``gap``) the pooled
    spacing model with the GP on top of it, both identified by the ``car_following`` stage on the train pairs."""
    root = config.CAR_FOLLOWING_PLANTS
    name = "controller_gap" if gap else "controller"
    return _model(f"car_following/{name}", car_following_export()["controllers"]["gap" if gap else "velocity"],
                  root / name)


def car_following_folds(plant):
    """The folds of a ``car_following`` or ``car_following_idm`` plant, ``(driver, controller, plant model)``: the
    drivers of ``models/car_following_plants/`` against :func:`car_following_controller`."""
    root = config.CAR_FOLLOWING_PLANTS
    exported = car_following_export()
    controller = car_following_controller()
    if plant.model == "car_following_idm":
        if exported.get("idm") is None:
            raise PipelineError(f"{root / 'drivers.json'}: no calibrated IDM (car_following.comparison.models lacks idm)")
        return [(None, controller, HVModel("car_following/idm", (0.0,) * 4, (0.0,) * 4,
                                           follower=("idm", tuple(map(float, exported["idm"]["values"])))))]
    family = plant.car_following_drivers
    if family not in CAR_FOLLOWING_DRIVERS:
        raise PipelineError(f"params.yaml: montecarlo car_following plant drivers = {family!r}; use one of "
                            f"{', '.join(CAR_FOLLOWING_DRIVERS)}")
    folds = [(d["name"], controller, _model(f"car_following/{d['name']}", d, root / "gp"))
             for d in exported["drivers"] if d[family]]
    if not folds:
        raise PipelineError(f"{root / 'drivers.json'}: no {family} drivers; remove the plant from montecarlo.plants")
    return folds


def population_draws(seed, count, n):
    """The drivers (fold indices ``0..n-1``) of a population (or car_following) plant's rollouts ``0..count-1``: each a uniform draw
    of its own seeded stream, so that rollout ``i`` meets the same driver in every configuration and sample size."""
    return [int(np.random.default_rng([int(seed), POPULATION_STREAM, i]).integers(n)) for i in range(int(count))]


def plant_health(mc, plant):
    """Whether a plant definition's human GPs are sound: ``{"degenerate": [model names], "checked": n}``.

    Reads each fold's plant GP's ``health.json`` (written by ``train_gp`` and ``plant_models``,
    :mod:`pipeline.gp.health`); a GP whose fit is still degenerate after its refit is named, so that the
    Monte Carlo never uses one silently."""
    bad, checked = [], 0
    for _, _, model in plant_folds(mc, plant):
        if model.gp_dir is None:   # a human without a GP (the car-following IDM)
            continue
        path = Path(model.gp_dir) / "health.json"
        if path.exists():
            checked += 1
            if json.loads(path.read_text())["degenerate"]:
                bad.append(model.name)
    return {"degenerate": bad, "checked": checked}


def gap_controller(fold):
    """The model of a controller whose prediction answers the gap (``spacing_prediction: true``) in ``fold``:
    ``own_gap/controller`` (no fold) or ``lodo_gap/<fold>/controller`` (the other drivers' spacing model)."""
    name = "own_gap/controller" if fold is None else f"lodo_gap/{fold}/controller"
    if not (PLANTS / _resolved(name) / "arx.json").exists():
        raise PipelineError(f"{PLANTS / name}: missing; a controller with spacing_prediction needs the gap plants "
                            f"({'own_gap' if fold is None else 'lodo_gap'}) in montecarlo.plants and "
                            "`dvc repro plant_models`")
    return _controller(name)


def plant_correlation(plant):
    """The AR(1) coefficient of a plant definition (``estimated``: from ``models/plants/noise.json``)."""
    rho = plant.correlation
    if rho == "estimated" and plant.model in CAR_FOLLOWING_KINDS:   # of the drivers' own GP's residuals
        rho = car_following_export()["rho"]
    elif rho == "estimated":
        rho = json.loads((PLANTS / "noise.json").read_text())["estimated"]
    rho = float(rho)
    if not -1.0 < rho < 1.0:
        raise PipelineError(f"params.yaml: montecarlo plant correlation {rho}; needs -1 < rho < 1")
    return rho
