"""The Monte-Carlo settings: the ``montecarlo`` params section read once, at the stage's edge.

:meth:`MonteCarlo.from_params` checks the section (the plant HV's speed limit, the plant GP's
form, the memory budget) and carries the closed loop's settings
(:class:`pipeline.study.control.ClosedLoop`); :func:`pipeline.montecarlo.tasks.make_tasks`,
:func:`pipeline.montecarlo.plants.plant_folds` and the stage helpers of
:mod:`pipeline.montecarlo.outputs` take it instead of the params file.
"""

from dataclasses import dataclass, field

from pipeline.common import config
from pipeline.common.errors import PipelineError
from pipeline.gp import memory
from pipeline.study.artifacts import plant_gp_form
from pipeline.study.control import ClosedLoop
from pipeline.study.plant_entry import entries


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
class Selection:
    """Plants and controllers a comparison runs (``montecarlo.compare.prediction_start`` / ``speed_limit``)."""

    plants: tuple
    controllers: tuple


@dataclass(frozen=True)
class Sweep:
    """``montecarlo.sweep``: the p_def values, the rollouts per point, and where to sweep what
    (``runs``: ``(scenario, plant, controllers)``)."""

    p_def: tuple
    rollouts: int
    runs: tuple

    @classmethod
    def of(cls, sw):
        try:
            runs = tuple((r["scenario"], r["plant"], tuple(r["controllers"])) for r in sw["runs"])
        except (KeyError, TypeError):
            raise PipelineError("params.yaml: montecarlo.sweep.runs must be a list of {scenario, plant, controllers}") \
                from None
        try:
            return cls(p_def=tuple(sw["p_def"]), rollouts=sw["rollouts"], runs=runs)
        except (KeyError, TypeError) as e:
            raise PipelineError(f"params.yaml: montecarlo.sweep: missing or malformed {e}") from None


@dataclass(frozen=True)
class Configuration:
    """One configuration of a comparison or a benchmark: a scenario and a plant of the Monte Carlo, with (where it
    is fixed) a controller, a cost profile and a number of rollouts."""

    scenario: str
    plant: str
    controller: str = None
    profile: str = None
    rollouts: int = None

    @classmethod
    def of(cls, c, where):
        """From its params mapping; an unknown key is a one-line error (``where``: the section's name)."""
        config.refuse_unknown(c, ("scenario", "plant", "controller", "profile", "rollouts"), where)
        return cls(scenario=c["scenario"], plant=c["plant"], controller=c.get("controller"), profile=c.get("profile"),
                   rollouts=None if c.get("rollouts") is None else int(c["rollouts"]))


@dataclass(frozen=True)
class Compare:
    """``montecarlo.compare``: the like-for-like costs (``like_for_like``: profile, scenario, plant), the published
    tightening's plant, the prediction start's and the speed limit's selections, and the other speed limit."""

    rollouts: int
    like_for_like: Configuration
    tightening_plant: str
    prediction_start: Selection
    speed_limit: Selection
    other_limit: object

    @classmethod
    def of(cls, c):
        try:
            ps, sl = c["prediction_start"], c["speed_limit"]
            like = Configuration.of(c["like_for_like"], "montecarlo.compare.like_for_like")
            return cls(rollouts=c["rollouts"], like_for_like=like,
                       tightening_plant=c["tightening"]["plant"],
                       prediction_start=Selection(tuple(ps["plants"]), tuple(ps["controllers"])),
                       speed_limit=Selection(tuple(sl["plants"]), tuple(sl["controllers"])), other_limit=sl["limit"])
        except (KeyError, TypeError) as e:
            raise PipelineError(f"params.yaml: montecarlo.compare: missing or malformed {e}") from None


@dataclass(frozen=True)
class Bench:
    """``montecarlo.bench``: one configuration (scenario, plant, controller) timed with each of ``workers``
    ``repeats`` times, and ``scale``'s larger configuration (a :class:`Configuration` with its ``rollouts``)."""

    rollouts: int
    repeats: int
    workers: tuple
    scenario: str
    plant: str
    controller: str
    scale: Configuration

    @classmethod
    def of(cls, b):
        try:
            return cls(rollouts=b["rollouts"], repeats=b["repeats"], workers=tuple(b["workers"]), scenario=b["scenario"],
                       plant=b["plant"], controller=b["controller"],
                       scale=Configuration.of(b["scale"], "montecarlo.bench.scale"))
        except (KeyError, TypeError) as e:
            raise PipelineError(f"params.yaml: montecarlo.bench: missing or malformed {e}") from None


@dataclass(frozen=True)
class MonteCarlo:
    """The ``montecarlo`` section (with ``seed`` and ``resources.memory_gb``) as typed settings.

    Attributes
    ----------
    closed_loop : ClosedLoop
        The controllers, scenarios and plant conventions of the ``mpc`` section.
    plants : dict
        ``montecarlo.plants``, ``{name: PlantEntry}`` (:class:`pipeline.study.plant_entry.PlantEntry`: a model kind,
        the AR(1) correlation of the human's deviation, whose drivers); an entry with ``datasets`` only when
        ``data.dataset`` is one of them (e.g. real drivers' plants, which only a dataset of car-following pairs has).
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
    plant_gp : PlantGP
        ``montecarlo.plant_gp`` (:class:`pipeline.study.artifacts.PlantGP`), checked.
    confidence : float
    bootstrap_resamples : int
    seed : int
    memory_gb : float or str
        ``resources.memory_gb`` (:meth:`budget`).
    section : dict
        The section as read, for the records that store it (MLflow's run parameters); :attr:`sweep`,
        :attr:`compare` and :attr:`bench` read their parts of it when a stage asks for them, so a stage reads
        only the keys its dvc.yaml entry declares.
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
    plant_gp: object
    confidence: float
    bootstrap_resamples: int
    seed: int
    memory_gb: object
    section: dict = field(default_factory=dict, compare=False, repr=False)

    def _part(self, key):
        if key not in self.section:
            raise PipelineError(f"params.yaml: montecarlo has no {key} section")
        return self.section[key]

    @property
    def sweep(self):
        """``montecarlo.sweep`` (:class:`Sweep`)."""
        return Sweep.of(self._part("sweep"))

    @property
    def compare(self):
        """``montecarlo.compare`` (:class:`Compare`)."""
        return Compare.of(self._part("compare"))

    @property
    def bench(self):
        """``montecarlo.bench`` (:class:`Bench`)."""
        return Bench.of(self._part("bench"))

    @classmethod
    def from_params(cls, params):
        """Read and check the section once; a bad value is a one-line :class:`PipelineError`."""
        need = lambda *k: config.section(params, "montecarlo", *k)   # noqa: E731
        mc = need()
        dataset = config.section(params, "data", "dataset")
        listed = entries(need("plants"))
        known = config.section(params, "data", "datasets")
        for name, plant in listed.items():
            unknown = [d for d in plant.datasets or () if d not in known]
            if unknown:
                raise PipelineError(f"params.yaml: montecarlo.plants.{name}.datasets names {', '.join(unknown)}, not "
                                    f"in data.datasets ({', '.join(known)})")
        kept = {k: v for k, v in listed.items() if v.runs_on(dataset)}
        return cls(closed_loop=ClosedLoop.from_params(params), plants=kept,
                   skipped_plants={k: list(v.datasets) for k, v in listed.items() if k not in kept},
                   scenarios=tuple(need("scenarios")), controllers=tuple(need("controllers")),
                   rollouts=int(need("rollouts")), chunk=int(need("chunk")), workers=int(need("workers")),
                   backend=need("backend"), scheduler=mc.get("scheduler"), include_noise=bool(need("include_noise")),
                   calibration=bool(mc.get("calibration", False)), hv_speed_limit=speed_limit(need("hv_speed_limit")),
                   plant_gp=plant_gp_form(need("plant_gp")), confidence=float(need("confidence")),
                   bootstrap_resamples=int(need("bootstrap_resamples")), seed=int(config.section(params, "seed")),
                   memory_gb=config.section(params, "resources", "memory_gb"), section=dict(mc))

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
