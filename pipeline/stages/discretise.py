"""Stage ``discretise``: Pade + ZOH of every identified TF and of eq. (11) -> models/arx.json (eq. 2-3)."""

import json

from pipeline import paper
from pipeline.common import config
from pipeline.study.artifacts import GROUPS
from pipeline.common.atomic import write_json
from pipeline.hv.tf import HumanTF


def main(params):
    p = config.section(params, "discretise")
    dt = params["sample_time"]
    tf_data = json.loads(config.TF_JSON.read_text())
    out = {"sample_time": dt, "pade_order": p["pade_order"],
           "equation": "v_k = -sum_i c_i v_{k-i} + sum_i b_i vN_{k-i}, i = 1..4   [paper eq. 3]"}

    def entry(tf):
        return {"tf": tf.to_dict(), **tf.discretise(dt, p["pade_order"]).to_dict()}

    out["fitted"] = entry(HumanTF(**tf_data["fitted"]))
    out["paper"] = entry(HumanTF(**paper.EQ11))
    for section in GROUPS.values():   # k-fold leave-out fits keep the drivers they leave out (``held_out``)
        out[section] = {name: {**entry(HumanTF(**fit["tf"])), **({"held_out": fit["held_out"]} if "held_out" in fit else {})}
                        for name, fit in tf_data.get(section, {}).items()}
    write_json(config.ARX_JSON, out)
    return out
