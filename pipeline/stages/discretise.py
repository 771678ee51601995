"""Stage ``discretise``: Pade + ZOH of every identified TF and of eq. (11) -> models/arx.json (eq. 2-3)."""

import json

from pipeline import config
from pipeline.atomic import write_json
from pipeline.errors import PipelineError
from pipeline.hv.arx import ARX
from pipeline.hv.tf import HumanTF

#: ``hv_model.arx_source`` prefixes and the models/arx.json section each names
GROUPS = {"driver": "drivers", "dataset": "datasets", "without": "leave_one_driver_out"}


def main(params):
    p = config.section(params, "discretise")
    dt = params["sample_time"]
    tf_data = json.loads(config.TF_JSON.read_text())
    out = {"sample_time": dt, "pade_order": p["pade_order"],
           "equation": "v_k = -sum_i c_i v_{k-i} + sum_i b_i vN_{k-i}, i = 1..4   [paper eq. 3]"}

    def entry(tf):
        return {"tf": tf.to_dict(), **tf.discretise(dt, p["pade_order"]).to_dict()}

    out["fitted"] = entry(HumanTF(**tf_data["fitted"]))
    out["paper"] = entry(HumanTF(**p["paper_tf"]))
    for section in GROUPS.values():
        out[section] = {name: entry(HumanTF(**fit["tf"])) for name, fit in tf_data.get(section, {}).items()}
    write_json(config.ARX_JSON, out)
    return out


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


def load_arx(params=None, source=None):
    """The ARX model the later stages use (``hv_model.arx_source``, or ``source``)."""
    source = source or config.section(params, "hv_model", "arx_source")
    return ARX.from_dict(arx_entry(json.loads(config.ARX_JSON.read_text()), source))
