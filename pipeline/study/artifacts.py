"""Where the stages' models live and how the later stages load them (models/arx.json, models/gp, models/plants)."""

import json
from dataclasses import dataclass

from pipeline.common import config
from pipeline.common.errors import PipelineError
from pipeline.gp.portable import PortableGP
from pipeline.hv.arx import ARX

#: ``hv_model.arx_source`` prefixes and the models/arx.json section each names
GROUPS = {"driver": "drivers", "dataset": "datasets", "without": "leave_one_driver_out"}
PLANTS = config.MODELS / "plants"
#: gp_metrics' choice of variant (pipeline/gp/grouped.py): what ``auto`` resolves to
GP_CHOICE = config.GP_METRICS.with_name("gp_choice.json")
#: the ``population`` stage's metrics and figure (the drivers' fitted parameters)
POPULATION_METRICS = config.GP_METRICS.with_name("population.json")
POPULATION_FIGURE = config.FIGURES / "population" / "drivers.png"
PLANT_GP_FORMS = ("grid", "exact")


def arx_entry(data, source):
    """The models/arx.json entry named by an ``hv_model.arx_source`` value."""
    if source in ("paper", "fitted"):
        return data[source]
    kind, _, name = str(source).partition(":")
    if kind not in GROUPS or not name:
        raise PipelineError(f"params.yaml: hv_model.arx_source = {source!r}; use paper, fitted, "
                            "driver:NAME, dataset:FILE or without:NAME")
    known = data.get(GROUPS[kind], {})
    if name not in known:
        raise PipelineError(f"params.yaml: hv_model.arx_source = {source!r}: {config.ARX_JSON} has no {kind} "
                            f"{name!r} (has {', '.join(sorted(known)) or 'none'})")
    return known[name]


def load_arx(source):
    """The ARX model (eq. 3) of ``models/arx.json`` named by an ``hv_model.arx_source`` value."""
    return ARX.from_dict(arx_entry(json.loads(config.ARX_JSON.read_text()), source))


def load_spacing(source, dt, pade_order=2):
    """A spacing model of ``models/spacing.json`` (:class:`pipeline.hv.spacing.DiscreteHuman`).

    ``source``: ``spacing:pooled``, ``spacing:driver:NAME`` (that driver's fit on all its runs) or
    ``spacing:without:NAME`` (the leave-one-driver-out fit of NAME's fold: the other drivers' runs).
    """
    from pipeline.hv.spacing import HumanModel

    if not config.SPACING_JSON.exists():
        raise PipelineError(f"{config.SPACING_JSON}: missing; run `dvc repro identify_spacing` first")
    data = json.loads(config.SPACING_JSON.read_text())
    if not data.get("fitted"):
        raise PipelineError(f"{config.SPACING_JSON}: no spacing response was identified (no run has positions); "
                            "remove the gap plants from montecarlo.plants")
    _, _, name = str(source).partition(":")
    if name == "pooled":
        fit = data["pooled"]
    elif name.startswith("driver:") and name[7:] in data["drivers"]:
        fit = data["drivers"][name[7:]]
    elif name.startswith("without:") and name[8:] in data.get("leave_one_driver_out", {}):
        fit = data["leave_one_driver_out"][name[8:]]
    else:
        raise PipelineError(f"spacing model {source!r}: {config.SPACING_JSON} has spacing:pooled, "
                            + ", ".join(f"spacing:driver:{d}" for d in sorted(data["drivers"]))
                            + "".join(f", spacing:without:{d}" for d in sorted(data.get("leave_one_driver_out", {}))))
    return HumanModel.from_dict(fit["model"], data["form"]).discretise(dt, pade_order)


def resolve_gp(variant, where="mpc.controller_gp"):
    """A params GP variant with ``auto`` resolved: the variant ``gp_metrics`` chose (the lowest
    leave-drivers-out RMSE among the sound fits, ``reports/metrics/gp_choice.json``)."""
    if variant != "auto":
        return variant
    if not GP_CHOICE.exists():
        raise PipelineError(f"{where}: auto needs {GP_CHOICE}; run `dvc repro gp_metrics` first")
    return json.loads(GP_CHOICE.read_text())["variant"]


def load_gp(variant):
    """The exported GP ``models/gp/<variant>`` (``auto``: :func:`resolve_gp`)."""
    variant = resolve_gp(variant)
    path = config.GP_MODELS / variant
    if not (path / "portable.npz").exists():
        raise PipelineError(f"{path}: no exported GP; run `dvc repro train_gp@{variant}` first")
    return PortableGP.load(path)


@dataclass(frozen=True)
class PlantGP:
    """``montecarlo.plant_gp``: how a Monte-Carlo plant's GP is evaluated at every step.

    ``form``: ``grid`` (its mean and variance tabulated on a grid of ``spacing`` m/s over its support points
    widened by ``margin`` lengthscales, the spacing halved at most ``halvings`` times until the mean's
    interpolation error is within ``tolerance`` m/s: :func:`pipeline.gp.grid.tabulate_within`) or ``exact``.
    """

    form: str
    spacing: float = None
    tolerance: float = None
    halvings: int = 2
    margin: float = None

    KEYS = ("form", "spacing", "tolerance", "halvings", "margin")


def plant_gp_form(form):
    """``montecarlo.plant_gp`` as a :class:`PlantGP`, checked: a form other than ``grid`` or ``exact``, a grid
    without its spacing or margin, an unknown key: one-line errors."""
    where = "params.yaml: montecarlo.plant_gp"
    if not isinstance(form, dict) or form.get("form") not in PLANT_GP_FORMS:
        got = form.get("form") if isinstance(form, dict) else form
        raise PipelineError(f"{where}.form = {got!r}; use one of {', '.join(PLANT_GP_FORMS)}")
    config.refuse_unknown(form, PlantGP.KEYS, "montecarlo.plant_gp")
    missing = [k for k in ("spacing", "margin") if form["form"] == "grid" and form.get(k) is None]
    if missing:
        raise PipelineError(f"{where}: a grid needs {' and '.join(missing)}")
    values = {k: float(form[k]) for k in ("spacing", "tolerance", "margin") if form.get(k) is not None}
    if form.get("halvings") is not None:
        values["halvings"] = int(form["halvings"])
    return PlantGP(form=form["form"], **values)


def spacing_drivers():
    """The drivers with a spacing model in ``models/spacing.json``, or ``None`` when none was identified."""
    if not config.SPACING_JSON.exists():
        return None
    data = json.loads(config.SPACING_JSON.read_text())
    return set(data["drivers"]) if data.get("fitted") else None

