"""One ``montecarlo.plants`` entry, typed: which human a Monte-Carlo plant simulates, read once at a stage's edge.

``plant_models`` reads the entries to decide which gap-answering models to train, the Monte-Carlo stages to
build each plant's folds (:func:`pipeline.montecarlo.plants.plant_folds`) and the report to say which human a
plant is.  The entries' keys (docs/montecarlo.md): ``model`` (one of :data:`MODEL_KINDS`), ``correlation`` (the
AR(1) coefficient of the human's standardised deviation, or ``estimated``), ``drivers`` (whose fits a
``population`` or ``car_following`` plant draws from) and ``datasets`` (the datasets it runs on; left out: all).
"""

from dataclasses import dataclass

from pipeline.common import config
from pipeline.common.errors import PipelineError

MODEL_KINDS = ("own", "leave_one_driver_out", "fitted_tf", "own_gap", "lodo_gap", "population", "car_following",
               "car_following_idm")
KEYS = ("model", "correlation", "drivers", "datasets")


@dataclass(frozen=True)
class PlantEntry:
    """A ``montecarlo.plants`` entry (the module doc); a key left out keeps the code's default.

    Attributes
    ----------
    model : str
    correlation : float or "estimated"
    drivers : str, optional
        ``population``: ``lodo_gap`` (default) or ``lodo``; ``car_following``: ``population`` (default) or ``tail``.
    datasets : tuple of str, optional
        ``None``: every dataset.
    """

    model: str
    correlation: object = 0.0
    drivers: str = None
    datasets: tuple = None

    @classmethod
    def of(cls, name, raw):
        """The entry ``name`` from its params mapping; a missing model, an unknown model or key: a one-line
        :class:`PipelineError` naming the entry."""
        where = f"montecarlo.plants.{name}"
        if not isinstance(raw, dict) or "model" not in raw:
            raise PipelineError(f"{config.PARAMS_FILE}: {where}: needs a model (one of {', '.join(MODEL_KINDS)})")
        config.refuse_unknown(raw, KEYS, where)
        if raw["model"] not in MODEL_KINDS:
            raise PipelineError(f"{config.PARAMS_FILE}: {where}: model {raw['model']!r}; use one of "
                                f"{', '.join(MODEL_KINDS)}")
        datasets = raw.get("datasets")
        return cls(model=raw["model"], correlation=raw.get("correlation", 0.0),
                   drivers=raw.get("drivers"), datasets=None if datasets is None else tuple(map(str, datasets)))

    def runs_on(self, dataset):
        """Whether the plant runs on the dataset ``dataset`` (``datasets`` left out: on every one)."""
        return self.datasets is None or dataset in self.datasets

    @property
    def population_drivers(self):
        """Whose fitted models a ``population`` plant's drivers are: each driver's gap-answering fit (``lodo_gap``,
        the default) or the velocity-only one (``lodo``)."""
        return self.drivers or "lodo_gap"

    @property
    def car_following_drivers(self):
        """Which of the ``car_following`` stage's drivers a ``car_following`` plant draws: ``population`` (the
        default: those whose fit stopped on no bound) or ``tail``."""
        return self.drivers or "population"


def entries(raw):
    """``{name: PlantEntry}`` of the ``montecarlo.plants`` mapping ``raw``, in its order."""
    return {name: PlantEntry.of(name, p) for name, p in dict(raw).items()}
