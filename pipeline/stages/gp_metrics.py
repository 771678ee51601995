"""Stage ``gp_metrics``: the per-variant metrics gathered into reports/metrics/gp.json, and the variant that
predicts drivers it was not conditioned on best (``reports/metrics/gp_choice.json``: what ``auto`` in
``mpc.controller_gp``, ``mpc.plant_gp`` and ``montecarlo.mismatch_gp`` resolves to; :mod:`pipeline.gp.grouped`)."""

import json

from pipeline.common import config
from pipeline.common.atomic import write_json
from pipeline.common.errors import PipelineError
from pipeline.gp.grouped import choose
from pipeline.study.artifacts import GP_CHOICE


def main(params):
    variants = config.section(params, "gp", "variants")
    out = {}
    for v in variants:
        path = config.GP_METRICS_DIR / f"{v}.json"
        if not path.exists():
            raise PipelineError(f"{path}: missing; run `dvc repro train_gp@{v}` first")
        out[v] = json.loads(path.read_text())
    choice = choose({v: out[v]["grouped"] for v in variants}, {v: out[v]["health"]["degenerate"] for v in variants})
    choice["scores"] = {v: {k: out[v]["grouped"][k] for k in ("rmse", "nlpd", "folds")}
                        | {"test_rmse": out[v]["rmse_arx_gp_mean"], "degenerate": out[v]["health"]["degenerate"]}
                        for v in variants}
    write_json(config.GP_METRICS, out)
    write_json(GP_CHOICE, choice)
    return out
