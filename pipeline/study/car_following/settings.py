"""The car_following stage's settings (params.yaml ``car_following``) and the human models' parameter names.
"""

from dataclasses import dataclass

import numpy as np

from pipeline.gp.settings import GPVariant
from pipeline.hv import carfollowing as cf
from pipeline.hv.pairs import (
    AGGREGATES,
    OBJECTIVES,
)
from pipeline.hv.spacing import HumanModel
from pipeline.hv.tf import HumanTF

TF_NAMES = HumanTF.NAMES                       # K, Tz, gamma, Tw, Td


HUMAN_NAMES = HumanModel.NAMES + ("anchor",)   # ... k_g, g0, h, anchor


@dataclass(frozen=True)
class CarFollowingSettings:
    """The ``car_following`` params section (plus the bounds of eq. 1 and of the spacing model), read once."""

    comparison: tuple
    objectives: tuple
    comparison_aggregate: str
    human_objective: str
    human_aggregate: str
    human_bounds: dict
    tf_bounds: dict
    maxiter: int
    popsize: int
    protocol_tolerance: float
    gp: GPVariant
    gp_subsample: int
    band_samples: int
    band_level: float
    plant_tail: float
    driver_level: float
    plant_tail_speed: float
    workers: int
    backend: str
    dt: float
    pade_order: int
    seed: int

    @classmethod
    def from_params(cls, params):
        from pipeline.common import config

        s = config.section(params, "car_following")
        human = config.section(params, "car_following", "human")
        bounds = {k: tuple(map(float, v)) for k, v in human["bounds"].items()}
        missing = [n for n in HUMAN_NAMES if n not in bounds]
        if missing:
            raise ValueError(f"car_following.human.bounds: missing {', '.join(missing)}")
        unknown = [m for m in s["comparison"]["models"] if m not in cf.MODELS]
        if unknown:
            raise ValueError(f"car_following.comparison.models: unknown {', '.join(unknown)}; use {', '.join(cf.MODELS)}")
        for key, values, allowed in (("comparison.objectives", s["comparison"]["objectives"], OBJECTIVES),
                                     ("comparison.aggregate", [s["comparison"]["aggregate"]], AGGREGATES),
                                     ("human.objective", [human["objective"]], OBJECTIVES),
                                     ("human.aggregate", [human["aggregate"]], AGGREGATES)):
            bad = [v for v in values if v not in allowed]
            if bad:
                raise ValueError(f"car_following.{key}: unknown {', '.join(map(str, bad))}; use {', '.join(allowed)}")
        return cls(comparison=tuple(s["comparison"]["models"]), objectives=tuple(s["comparison"]["objectives"]),
                   comparison_aggregate=s["comparison"]["aggregate"], human_objective=human["objective"],
                   human_aggregate=human["aggregate"], human_bounds=bounds,
                   tf_bounds={k: tuple(map(float, v)) for k, v in config.section(params, "identify", "bounds").items()},
                   maxiter=int(s["optimiser"]["maxiter"]), popsize=int(s["optimiser"]["popsize"]),
                   protocol_tolerance=float(s["protocol_tolerance"]),
                   gp=GPVariant.of("sparse", config.section(params, "gp", "sparse"),
                                   health=config.section(params, "gp", "health")),
                   gp_subsample=int(config.section(params, "gp_data", "subsample")),
                   band_samples=int(s["band"]["samples"]), band_level=float(s["band"]["level"]),
                   plant_tail=float(s["plants"]["tail"]), plant_tail_speed=float(s["plants"]["tail_speed"]),
                   driver_level=float(s["driver_intervals"]), workers=int(s["workers"]),
                   backend=s["backend"], dt=float(params["sample_time"]),
                   pade_order=int(config.section(params, "discretise", "pade_order")), seed=int(params["seed"]))


def human_of(x, names=HUMAN_NAMES):
    """``(HumanModel, anchor)`` of a parameter vector over ``names``."""
    d = dict(zip(names, (float(v) for v in x)))
    return HumanModel.from_dict(d, "lag"), d.get("anchor", 0.0)


def names_of(kind):
    """The parameter names of a model kind, in the order of its vector."""
    return cf.names(cf.MODELS[kind]) if kind in cf.MODELS else HUMAN_NAMES if kind == "human" else TF_NAMES


def vector(fit):
    """A calibration's parameter vector (its ``parameters`` in the order of :func:`names_of`, whatever the order
    of the dict, e.g. one read back from key-sorted JSON)."""
    return np.array([fit["parameters"][n] for n in names_of(fit["kind"])], dtype=float)
