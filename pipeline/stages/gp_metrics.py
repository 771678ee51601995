"""Stage ``gp_metrics``: the per-variant metrics gathered into reports/metrics/gp.json."""

import json

from pipeline.common import config
from pipeline.common.atomic import write_json
from pipeline.common.errors import PipelineError


def main(params):
    variants = config.section(params, "gp", "variants")
    out = {}
    for v in variants:
        path = config.GP_METRICS_DIR / f"{v}.json"
        if not path.exists():
            raise PipelineError(f"{path}: missing; run `dvc repro train_gp@{v}` first")
        out[v] = json.loads(path.read_text())
    write_json(config.GP_METRICS, out)
    return out
