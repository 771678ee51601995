"""Where the stages' models live and how the later stages load them (models/arx.json, models/gp, models/plants)."""

import json

from pipeline.common import config
from pipeline.common.errors import PipelineError
from pipeline.gp.portable import PortableGP
from pipeline.hv.arx import ARX

#: ``hv_model.arx_source`` prefixes and the models/arx.json section each names
GROUPS = {"driver": "drivers", "dataset": "datasets", "without": "leave_one_driver_out"}
PLANTS = config.MODELS / "plants"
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


def load_gp(variant):
    """The exported GP ``models/gp/<variant>``."""
    path = config.GP_MODELS / variant
    if not (path / "portable.npz").exists():
        raise PipelineError(f"{path}: no exported GP; run `dvc repro train_gp@{variant}` first")
    return PortableGP.load(path)


def plant_gp_form(form):
    """``montecarlo.plant_gp`` (how the Monte-Carlo plant's GP is evaluated: ``grid`` or ``exact``), checked."""
    if form.get("form") not in PLANT_GP_FORMS:
        raise PipelineError(f"params.yaml: montecarlo.plant_gp.form = {form.get('form')!r}; "
                            f"use one of {', '.join(PLANT_GP_FORMS)}")
    return form
