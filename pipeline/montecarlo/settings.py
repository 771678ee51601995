"""The Monte-Carlo settings: the ``montecarlo`` params section read once, at the stage's edge.

:meth:`MonteCarlo.from_params` checks the section (the plant HV's speed limit, the plant GP's
form, the memory budget) and carries the closed loop's settings
(:class:`pipeline.study.control.ClosedLoop`); :func:`pipeline.montecarlo.tasks.make_tasks`,
:func:`pipeline.montecarlo.plants.plant_folds` and the stage helpers of
:mod:`pipeline.montecarlo.outputs` take it instead of the params file.
"""

from dataclasses import dataclass

from pipeline.common import config
from pipeline.common.errors import PipelineError
from pipeline.gp import memory
from pipeline.study.artifacts import plant_gp_form
from pipeline.study.control import ClosedLoop


def population_drivers(plant):
    """Whose fitted models a ``population`` plant's drivers are (its ``drivers`` entry, default ``lodo_gap``:
    each driver's gap-answering fit; ``lodo``: the velocity-only one)."""
    return plant.get("drivers", "lodo_gap")


def speed_limit(raw):
    """A plant HV speed limit in m/s from its params value (``None``: no limit, ``inf``), checked."""
    if raw is None:
        return float("inf")
    try:
        value = float(raw)
    except (TypeError, ValueError):
        value = float("nan")
    if not value > 0.0:
        raise PipelineError(f"params.yaml: montecarlo.hv_speed_limit = {raw!r}; needs a speed in m/s > 0, "
                            "or null for none")
    return value


@dataclass(frozen=True)
class MonteCarlo:
    """The ``montecarlo`` section (with ``seed`` and ``resources.memory_gb``) as typed settings.

    Attributes
    ----------
    closed_loop : ClosedLoop
        The controllers, scenarios and plant conventions of the ``mpc`` section.
    plants : dict
        ``montecarlo.plants``: each a model kind and the AR(1) correlation of the human's deviation; an entry
        with ``datasets`` only when ``data.dataset`` is one of them (e.g. real drivers' plants, which only a
        dataset of car-following pairs has).
    skipped_plants : dict
        ``{plant: its datasets}``: the entries left out for ``data.dataset``.
    scenarios, controllers : tuple of str
        ``montecarlo.scenarios`` and ``montecarlo.controllers`` (kinds or ``mpc.variants`` names).
    rollouts, chunk, workers : int
        Rollouts per configuration, per task, and the worker processes.
    backend : str
    scheduler : str or None
    include_noise, calibration : bool
    hv_speed_limit : float
        The plant HV's speed limit in m/s (``inf``: none).
    plant_gp : dict
        ``montecarlo.plant_gp``, its ``form`` checked (``grid`` or ``exact``).
    confidence : float
    bootstrap_resamples : int
    seed : int
    memory_gb : float or str
        ``resources.memory_gb`` (:meth:`budget`).
    """

    closed_loop: ClosedLoop
    plants: dict
    skipped_plants: dict
    scenarios: tuple
    controllers: tuple
    rollouts: int
    chunk: int
    workers: int
    backend: str
    scheduler: object
    include_noise: bool
    calibration: bool
    hv_speed_limit: float
    plant_gp: dict
    confidence: float
    bootstrap_resamples: int
    seed: int
    memory_gb: object

    @classmethod
    def from_params(cls, params):
        """Read and check the section once; a bad value is a one-line :class:`PipelineError`."""
        need = lambda *k: config.section(params, "montecarlo", *k)   # noqa: E731
        mc = need()
        dataset = config.section(params, "data", "dataset")
        listed = dict(need("plants"))
        known = config.section(params, "data", "datasets")
        for name, plant in listed.items():
            unknown = [d for d in plant.get("datasets", []) if d not in known]
            if unknown:
                raise PipelineError(f"params.yaml: montecarlo.plants.{name}.datasets names {', '.join(unknown)}, not "
                                    f"in data.datasets ({', '.join(known)})")
        kept = {k: v for k, v in listed.items() if dataset in v.get("datasets", [dataset])}
        return cls(closed_loop=ClosedLoop.from_params(params), plants=kept,
                   skipped_plants={k: list(v["datasets"]) for k, v in listed.items() if k not in kept},
                   scenarios=tuple(need("scenarios")), controllers=tuple(need("controllers")),
                   rollouts=int(need("rollouts")), chunk=int(need("chunk")), workers=int(need("workers")),
                   backend=need("backend"), scheduler=mc.get("scheduler"), include_noise=bool(need("include_noise")),
                   calibration=bool(mc.get("calibration", False)), hv_speed_limit=speed_limit(need("hv_speed_limit")),
                   plant_gp=dict(plant_gp_form(need("plant_gp"))), confidence=float(need("confidence")),
                   bootstrap_resamples=int(need("bootstrap_resamples")), seed=int(config.section(params, "seed")),
                   memory_gb=config.section(params, "resources", "memory_gb"))

    def plant(self, name):
        """The ``montecarlo.plants`` entry ``name``, checked."""
        if name not in self.plants:
            raise PipelineError(f"params.yaml: montecarlo has no plant {name!r} (has {', '.join(self.plants)})")
        return self.plants[name]

    def budget(self):
        """``resources.memory_gb`` in bytes now (``auto``: of what the machine has available)."""
        try:
            return memory.budget_bytes(self.memory_gb)
        except ValueError as e:
            raise PipelineError(f"params.yaml: {e}") from None
