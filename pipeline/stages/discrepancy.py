"""Stage ``discrepancy``: eq. (10) datasets -> data_processed/discrepancy.parquet."""

import pandas as pd

from pipeline.common import config
from pipeline.study.artifacts import load_arx
from pipeline.common.atomic import atomic_path
from pipeline.common.errors import PipelineError
from pipeline.gp.discrepancy import discrepancy_frame


def main(params):
    p = config.section(params, "gp_data")
    table = pd.read_parquet(config.RUNS)
    if not (table.split == "test").any():
        raise PipelineError("no test runs: name at least one in data.datasets.<dataset>.test in params.yaml")
    frame = discrepancy_frame(table, load_arx(config.section(params, "hv_model", "arx_source")), subsample=p["subsample"], offset=p["offset"])
    if not frame.train_sample.any():
        raise PipelineError("the GP training set is empty: no valid train samples after subsampling")
    with atomic_path(config.DISCREPANCY) as tmp:
        frame.to_parquet(tmp, index=False)
    return frame
