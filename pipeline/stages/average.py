"""Stage ``average``: per-scenario and pooled average traces -> data_processed/averages.parquet."""

import pandas as pd

from pipeline.common import config
from pipeline.common.atomic import atomic_path
from pipeline.data.average import average_table


def main(params):
    table = pd.read_parquet(config.RUNS)
    avg = average_table(table)
    with atomic_path(config.AVERAGES) as tmp:
        avg.to_parquet(tmp, index=False)
    return avg
