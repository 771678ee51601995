"""The Monte-Carlo collector: task results streamed into one Parquet file and per-step gap percentiles.

:class:`Collector` writes the rows of every rollout as results arrive and keeps the gap traces
in one memory-mapped scratch array per configuration, from which the per-step percentiles are
computed in blocks, so memory stays bounded however many rollouts a configuration has.
:func:`run_collect` checks the workers' memory, runs the tasks and collects them.
"""

import dataclasses
import logging
import resource
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.montecarlo.backends import execute
from pipeline.montecarlo.memory import check_memory

log = logging.getLogger(__name__)


PERCENTILES = (5, 25, 50, 75, 95)


class Collector:
    """Streams task results: rows to ``rows_path`` (Parquet, in task order), gap traces to memory-mapped
    scratch arrays (one per configuration, deleted at :meth:`close`).

    Parameters
    ----------
    rows_path : Path
        The Parquet file of one row per rollout.  Results arriving out of order wait (rows only, a few
        numbers each) until the tasks before them are written, so the file does not depend on the backend.
    sizes : dict
        ``{configuration: number of rollouts}`` (configurations as :attr:`Task.config`).
    steps : int
        Length of every gap trace.
    """

    def __init__(self, rows_path, sizes, steps):
        self.rows_path, self.sizes, self.steps = Path(rows_path), dict(sizes), int(steps)
        #: the folder of the memory-mapped traces (removed at close)
        self.scratch = Path(tempfile.mkdtemp(prefix="hvplatoon-gaps-"))
        self._traces, self._columns, self._pending = {}, {}, {}
        self.calibration = {}
        self._next = 0
        self._writer = None
        self.worker_maxrss_kb = {}

    def add(self, number, task, res):
        """Add the :class:`TaskResult` of task ``number`` (tasks are numbered from 0)."""
        cfg = task.config
        if cfg not in self._traces:
            path = self.scratch / f"{len(self._traces)}.npy"
            self._traces[cfg] = np.lib.format.open_memmap(path, mode="w+", dtype=np.float32,
                                                          shape=(self.sizes[cfg], self.steps))
        self._traces[cfg][res.indices] = res.gaps
        self.worker_maxrss_kb[res.pid] = max(self.worker_maxrss_kb.get(res.pid, 0), res.maxrss_kb)
        self._pending[number] = (task, res)
        while self._next in self._pending:
            self._write(*self._pending.pop(self._next))
            self._next += 1

    def _write(self, task, res):
        if res.calibration is not None:   # summed in task order, so the sums do not depend on arrival order
            self.calibration[task.config] = self.calibration.get(task.config, 0) + res.calibration
        n = len(res.indices)
        cols = {"scenario": pa.array([task.scenario] * n, pa.string()), "plant": pa.array([task.plant] * n, pa.string()),
                "controller": pa.array([task.name] * n, pa.string()),
                "p_def": pa.array(np.full(n, float(task.settings.p_def))),
                "rollout": pa.array(res.indices.astype(np.int64)), "fold": pa.array(list(task.rollout_folds), pa.string()),
                **{k: pa.array(np.asarray(v)) for k, v in res.summary.items()}}
        table = pa.table(cols)
        if self._writer is None:
            self.rows_path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = pq.ParquetWriter(self.rows_path, table.schema)
        self._writer.write_table(table)
        for k, v in cols.items():
            self._columns.setdefault(k, []).append(v.to_numpy(zero_copy_only=False))

    def frame(self):
        """All rows written so far as a DataFrame sorted by configuration and rollout."""
        import pandas as pd

        frame = pd.DataFrame({k: np.concatenate(v) for k, v in self._columns.items()})
        return frame.sort_values(["scenario", "plant", "controller", "p_def", "rollout"], ignore_index=True)

    def percentiles(self, block_bytes=16 << 20):
        """``{configuration: (len(PERCENTILES), steps)}`` of the gap traces, read in blocks of steps."""
        out = {}
        for cfg, mm in self._traces.items():
            cols = max(1, block_bytes // (4 * max(1, mm.shape[0])))
            q = np.empty((len(PERCENTILES), self.steps))
            for j in range(0, self.steps, cols):
                q[:, j:j + cols] = np.percentile(np.asarray(mm[:, j:j + cols], dtype=float), PERCENTILES, axis=0)
            out[cfg] = q
        return out

    def close(self):
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self._traces.clear()
        shutil.rmtree(self.scratch, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


@dataclasses.dataclass
class Collected:
    """What :func:`run_collect` gathered: the rows, the gap percentiles per configuration, the wall seconds, the
    peak resident set of this process and of each worker process (kB) and the calibration counts per configuration."""

    frame: object
    percentiles: dict
    seconds: float
    memory: dict
    calibration: dict


def run_collect(tasks, rows_path, steps, workers, backend="loky", desc="rollouts", scheduler=None, budget=None):
    """:func:`execute` into a :class:`Collector`; a :class:`Collected`.

    With ``budget`` (bytes), the workers' memory is checked first (:func:`check_memory`).
    """
    if budget is not None:
        check_memory(tasks, workers, budget)
    sizes = {}
    for t in tasks:
        sizes[t.config] = sizes.get(t.config, 0) + len(t.indices)
    with Collector(rows_path, sizes, steps) as col:
        seconds = execute(tasks, workers, backend, on_result=lambda n, r: col.add(n, tasks[n], r), desc=desc,
                          scheduler=scheduler)
        memory = {"main_maxrss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "worker_maxrss_kb": sorted(col.worker_maxrss_kb.values())}
        return Collected(col.frame(), col.percentiles(), seconds, memory, dict(col.calibration))
