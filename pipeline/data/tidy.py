"""From configured driver-log sources to the tidy long table.

:func:`load_runs` reads, validates, repairs (per policy) and resamples every
run; :data:`SCHEMA` (pandera) checks the table before it is written.
"""

from collections import Counter

import numpy as np
import pandas as pd
import pandera.pandas as pa

from pipeline.data import quality
from pipeline.data.pairs import is_pairs, read_pairs
from pipeline.data.readers import OPTIONAL, read_source
from pipeline.common.errors import DataError, PipelineError

_finite = pa.Check(lambda s: np.isfinite(s).all(), error="non-finite values")

SCHEMA = pa.DataFrameSchema(
    {
        "run_id": pa.Column(str),
        "driver": pa.Column(str),
        "scenario": pa.Column(str),
        "source": pa.Column(str),
        "split": pa.Column(str, pa.Check.isin(["train", "test"])),
        "time": pa.Column(float, pa.Check.ge(0.0)),
        "v_leader": pa.Column(float, _finite),
        "v_follower": pa.Column(float, _finite),
        "valid": pa.Column(bool),
        **{c: pa.Column(float, required=False, nullable=True) for c in OPTIONAL},
    },
    strict=True,
    ordered=False,
)


def process_run(raw, dt, max_gap, quality_params):
    """Validate, repair and resample one :class:`RawRun`.

    Returns
    -------
    frame : DataFrame
        The run on the uniform grid with a ``valid`` column.
    flags : list of dict
    """
    quality.check_structure(raw, max_gap=max_gap)
    q = quality_params
    flags = quality.find_flags(raw, q["speed_min"], q["speed_max"], q["accel_max"])
    frame, valid = quality.apply_policy(raw, flags, q["policy"])
    grid, gvalid = quality.resample(frame, valid, dt)
    grid["valid"] = gvalid
    return grid, flags


def read_all(sources):
    """Read every source (a log file, or a folder of car-following pairs); two files defining one run id is an error."""
    runs, origin = [], {}
    for spec in sources:
        for run in read_pairs(spec["path"], units=spec.get("units")) if is_pairs(spec) else read_source(spec):
            if run.run_id in origin:
                raise DataError(run.source, f"run id also defined in {origin[run.run_id]}", run=run.run_id)
            origin[run.run_id] = run.source
            runs.append(run)
    return runs


def assign_split(run_ids, train, test):
    """Map each run id to ``train`` or ``test``; unnamed runs go to train.

    Returns
    -------
    split : dict
    unnamed : list of str
        Runs named in neither list.
    """
    ids = set(run_ids)
    for kind, names in (("train", train), ("test", test)):
        missing = [n for n in names if n not in ids]
        if missing:
            raise PipelineError(f"configured {kind} run(s) {', '.join(missing)} not found in the ingested data "
                                f"(runs are: {', '.join(sorted(ids))})")
    both = set(train) & set(test)
    if both:
        raise PipelineError(f"run(s) {', '.join(sorted(both))} are in both the train and the test split")
    split = {r: ("test" if r in set(test) else "train") for r in run_ids}
    unnamed = sorted(r for r in run_ids if r not in set(train) and r not in set(test))
    return split, unnamed


def load_runs(sources, dt, max_gap, quality_params, train=(), test=(), progress=None, with_clocks=False):
    """Read, validate, repair and resample all runs into one tidy table.

    Returns
    -------
    table : DataFrame
        One row per (run, grid time); see :data:`SCHEMA`.
    flags : list of dict
    unnamed : list of str
        Runs that went to train because no split named them.
    clocks : dict, with ``with_clocks`` only
        Each run's raw clock (:func:`pipeline.data.quality.clock`).
    """
    raws = read_all(sources)
    train = list(train) + [r.run_id for r in raws if r.split == "train"]
    test = list(test) + [r.run_id for r in raws if r.split == "test"]
    split, unnamed = assign_split([r.run_id for r in raws], train, test)
    frames, flags, clocks = [], [], {}
    for raw in progress(raws) if progress else raws:
        grid, fl = process_run(raw, dt, max_gap, quality_params)
        clocks[raw.run_id] = quality.clock(raw)
        grid.insert(0, "run_id", raw.run_id)
        grid.insert(1, "driver", raw.driver)
        grid.insert(2, "scenario", raw.scenario)
        grid.insert(3, "source", raw.source)
        grid.insert(4, "split", split[raw.run_id])
        frames.append(grid)
        flags.extend(fl)
    table = pd.concat(frames, ignore_index=True)
    table = SCHEMA.validate(table)
    return (table, flags, unnamed, clocks) if with_clocks else (table, flags, unnamed)


def summarise_flags(flags):
    """Counts of flags by run and kind, for reports and the validate command."""
    by_run = {}
    for (run, kind), n in sorted(Counter((f["run"], f["kind"]) for f in flags).items()):
        by_run.setdefault(run, {})[kind] = n
    return by_run
