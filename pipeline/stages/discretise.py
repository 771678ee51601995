"""Stage ``discretise``: Pade + ZOH of the fitted and the paper's TF -> models/arx.json (eq. 2-3)."""

import json

from pipeline import config
from pipeline.atomic import write_json
from pipeline.errors import PipelineError
from pipeline.hv.arx import ARX
from pipeline.hv.tf import HumanTF


def main(params):
    p = config.section(params, "discretise")
    dt = params["sample_time"]
    fitted = HumanTF(**json.loads(config.TF_JSON.read_text())["fitted"])
    paper = HumanTF(**p["paper_tf"])
    out = {"sample_time": dt, "pade_order": p["pade_order"],
           "equation": "v_k = -sum_i c_i v_{k-i} + sum_i b_i vN_{k-i}, i = 1..4   [paper eq. 3]"}
    for name, tf in (("fitted", fitted), ("paper", paper)):
        out[name] = {"tf": tf.to_dict(), **tf.discretise(dt, p["pade_order"]).to_dict()}
    write_json(config.ARX_JSON, out)
    return out


def load_arx(params, source=None):
    """The ARX model the later stages use (``hv_model.arx_source``: paper | fitted)."""
    source = source or config.section(params, "hv_model", "arx_source")
    data = json.loads(config.ARX_JSON.read_text())
    if source not in ("paper", "fitted"):
        raise PipelineError(f"params.yaml: hv_model.arx_source = {source!r}; use paper or fitted")
    return ARX.from_dict(data[source])
