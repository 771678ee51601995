"""Monte-Carlo rollouts as tasks: in this process, in a joblib (loky) pool or on a Dask cluster, streamed.

A :class:`Task` is a chunk of rollout indices of one scenario x plant x
controller (x fold) with everything a worker needs (settings, where the
models are); :func:`run_task` runs the chunk in lockstep
(:func:`pipeline.mpc.montecarlo.rollouts`) and returns its rows and gap
traces.  A rollout's numbers depend only on (seed, scenario, plant, index):
not on the chunk, the worker or the backend (``tests/test_distribute.py``
runs the same rollouts in this process, in loky workers and on a Dask
``LocalCluster`` and compares them bit for bit).

:func:`execute` hands results to a callback as they arrive;
:class:`Collector` streams the rows into a Parquet file and the gap traces
into one memory-mapped scratch array per configuration, from which the
per-step percentiles are computed in blocks, so memory stays bounded however
many rollouts a configuration has.
"""

import dataclasses
import json
import logging
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline import config, study
from pipeline.errors import PipelineError
from pipeline.gp import memory as size
from pipeline.gp.grid import GriddedGP
from pipeline.gp.portable import PortableGP
from pipeline.mpc.closed_loop import PlantOptions, make_controller
from pipeline.mpc.montecarlo import rollout_rng, rollouts
from pipeline.parallel import BACKENDS, map_unordered
from pipeline.progress import progress

PERCENTILES = (5, 25, 50, 75, 95)

log = logging.getLogger(__name__)

# per-process caches: a worker loads each GP and builds each controller once
_GPS, _CONTROLLERS = {}, {}


@dataclasses.dataclass(frozen=True)
class Task:
    """A chunk of rollouts of one scenario x plant x controller (x fold): everything a worker needs."""

    scenario: str
    plant: str
    controller: str
    settings: object
    controller_model: object        # pipeline.study.HVModel
    plant_model: object
    segments: tuple
    duration: float
    spacing: float
    exclude_start: float
    correlation: float
    include_noise: bool
    seed: int
    indices: tuple
    fold: str = None
    plant_options: object = PlantOptions()
    label: str = None               # the configuration's name in the results when not the controller kind
    calibrate: bool = False         # also count how the predicted HV positions met the realised ones

    @property
    def name(self):
        return self.label or self.controller

    @property
    def config(self):
        """The configuration the rollouts belong to: ``(scenario, plant, name, p_def)``."""
        return (self.scenario, self.plant, self.name, float(self.settings.p_def))


@dataclasses.dataclass
class TaskResult:
    indices: np.ndarray
    summary: dict
    gaps: np.ndarray       # (len(indices), steps), float32
    seconds: float
    maxrss_kb: int
    pid: int
    calibration: np.ndarray = None   # (3, N) counts (pipeline.mpc.closed_loop.calibration) with Task.calibrate


def _keeps(model, grid=True):
    """What a worker keeps of ``model``'s GP: ``(grid path or None, whether it loads the GP itself)``.

    The grid alone when there is one wide enough to predict the prior off it (no ``N x N`` factor);
    a narrow grid and the GP for off the grid; the GP alone without a grid (or for a controller).
    """
    if grid and model.grid:
        return model.grid, GriddedGP.needs_gp(model.grid)
    return None, True


def _key(model, grid=True):
    """What identifies a GP a worker keeps: its directory and, for a plant, its grid."""
    return model.gp_dir, model.grid if grid else None


def _gp(model, grid=True):
    """The model's GP as a worker keeps it (:func:`_keeps`), loaded once per process."""
    key = _key(model, grid)
    if key not in _GPS:
        table, with_gp = _keeps(model, grid)
        exact = PortableGP.load(model.gp_dir) if with_gp else None
        _GPS[key] = GriddedGP.load(table, gp=exact) if table else exact
    return _GPS[key]


def run_task(task):
    """Run a task's rollouts in lockstep; a :class:`TaskResult`.  Same numbers in any process."""
    t0 = time.perf_counter()
    key = (task.controller, task.settings, task.controller_model)
    if key not in _CONTROLLERS:
        m = task.controller_model
        _CONTROLLERS[key] = make_controller(task.controller, task.settings, arx=m.arx(),
                                            gp=_gp(m, grid=False) if task.controller == "gp" else None)
    pm = task.plant_model
    rngs = [rollout_rng(task.seed, task.scenario, task.plant, i) for i in task.indices]
    out = rollouts(_CONTROLLERS[key], pm.arx(), _gp(pm), task.settings, [list(s) for s in task.segments],
                   task.duration, task.spacing, rngs, task.correlation, task.include_noise, task.exclude_start,
                   task.plant_options, task.calibrate)
    return TaskResult(np.asarray(task.indices), out[0], out[1].astype(np.float32), time.perf_counter() - t0,
                      resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, os.getpid(),
                      out[2] if task.calibrate else None)


def chunked(indices, chunk):
    """``indices`` in consecutive chunks of at most ``chunk``."""
    return [tuple(indices[i:i + chunk]) for i in range(0, len(indices), chunk)]


def make_tasks(params, scenario, plant_name, controller, count, p_def=None, chunk=None, profile=None, label=None,
               calibrate=False, hv_speed_limit=study.KEEP, **overrides):
    """The :class:`Task` chunks of ``count`` rollouts of one configuration (the ``mpc`` and ``montecarlo`` params).

    ``profile`` (default ``mpc.profile``) and ``overrides`` set the controller (:func:`pipeline.study.mpc_settings`)
    and the plant's conventions; ``label`` names the configuration in the results (default: the controller).
    The plant's HV obeys ``montecarlo.hv_speed_limit`` unless ``hv_speed_limit`` says otherwise (``None``: no limit).
    Under ``leave_one_driver_out`` rollout ``i`` is driver ``i mod n_drivers`` (that fold's models).
    """
    mc = config.section(params, "montecarlo")
    mpc = config.section(params, "mpc")
    if plant_name not in mc["plants"]:
        raise PipelineError(f"params.yaml: montecarlo has no plant {plant_name!r} (has {', '.join(mc['plants'])})")
    plant = mc["plants"][plant_name]
    if p_def is not None:
        overrides["p_def"] = float(p_def)
    options = dataclasses.replace(study.plant_options(params, profile),
                                  v_max=study.hv_speed_limit(params, hv_speed_limit))
    folds = study.plant_folds(params, plant)
    segments = tuple(tuple(x) for x in study.scenario_segments(params, scenario))
    tasks = []
    for f, (fold, cm, pm) in enumerate(folds):
        kind, variant = study.controller_variant(params, controller, fold)
        s = study.mpc_settings(params, kind=kind, profile=profile, **{**variant, **overrides})
        idx = [i for i in range(count) if i % len(folds) == f]
        for part in chunked(idx, chunk or mc["chunk"]):
            tasks.append(Task(scenario, plant_name, kind, s, cm, pm, segments, float(mpc["duration"]),
                              float(mpc["initial_spacing"]), float(mpc["exclude_start"]), study.plant_correlation(plant),
                              bool(mc["include_noise"]), int(params["seed"]), part, fold, options,
                              label or (controller if controller != kind else None), calibrate))
    return tasks


def execute(tasks, workers, backend="loky", on_result=None, desc="rollouts", scheduler=None):
    """Run ``tasks``; ``on_result(task_number, result)`` as each finishes (in any order); the wall seconds.

    ``workers == 1`` runs them in this process; otherwise ``backend`` ``loky`` (a joblib process pool of
    ``workers``) or ``dask`` (the scheduler at ``scheduler`` or ``$DASK_SCHEDULER_ADDRESS``, else a
    ``LocalCluster`` of ``workers`` worker processes started for the call).
    """
    if backend not in BACKENDS:
        raise PipelineError(f"params.yaml: montecarlo.backend = {backend!r}; use one of {', '.join(BACKENDS)}")
    total = sum(len(t.indices) for t in tasks)
    t0 = time.perf_counter()
    with progress(total=total, desc=desc, unit="rollout") as bar:
        for n, res in _results(tasks, workers, backend, scheduler):
            if on_result is not None:
                on_result(n, res)
            bar.update(len(res.indices))
    return time.perf_counter() - t0


def _results(tasks, workers, backend, scheduler):
    yield from map_unordered(run_task, tasks, workers, backend, scheduler)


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
        self._scratch = Path(tempfile.mkdtemp(prefix="hvplatoon-gaps-"))
        self._traces, self._columns, self._pending = {}, {}, {}
        self.calibration = {}
        self._next = 0
        self._writer = None
        self.worker_maxrss_kb = {}

    def add(self, number, task, res):
        """Add the :class:`TaskResult` of task ``number`` (tasks are numbered from 0)."""
        cfg = task.config
        if cfg not in self._traces:
            path = self._scratch / f"{len(self._traces)}.npy"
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
                "rollout": pa.array(res.indices.astype(np.int64)), "fold": pa.array([task.fold] * n, pa.string()),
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
        shutil.rmtree(self._scratch, ignore_errors=True)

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


def worker_bytes(tasks):
    """Peak bytes of one worker that runs ``tasks``: a process plus every GP it loads and keeps.

    A worker caches each GP it meets (plant and controller, one per fold), as
    :func:`_keeps` says: a plant on a grid keeps the table (twice its file: the
    values and the spline coefficients), an exact GP its ``N x N`` factor; the
    rollouts' state is small.
    """
    held, seen = {}, set()
    for t in tasks:
        for m, grid in ((t.plant_model, True), (t.controller_model, False)):
            if m is None or not m.gp_dir or _key(m, grid) in seen:
                continue
            seen.add(_key(m, grid))     # many tasks share a model: read its files once
            table, with_gp = _keeps(m, grid)
            if table:
                held[("grid", table)] = 2 * Path(table).stat().st_size
            if with_gp:
                meta = json.loads((Path(m.gp_dir) / "portable.json").read_text())
                held[("gp", m.gp_dir)] = size.exported_bytes(meta["variant"], meta.get("n_support", 0),
                                                             m=meta.get("n_support", 0))
    return size.PROCESS_BYTES + sum(held.values()), len(held)


def check_memory(tasks, workers, budget):
    """One log line with the workers' memory; :class:`PipelineError` when it exceeds ``budget`` bytes."""
    per, n_gps = worker_bytes(tasks)
    procs = max(int(workers), 1)
    need = per * procs
    line = (f"{sum(len(t.indices) for t in tasks):,} rollouts on {procs} worker(s); {n_gps} GPs per worker, "
            f"about {size.gib(per):.2f} GiB each, {size.gib(need):.2f} GiB of a {size.gib(budget):.1f} GiB budget")
    if need > budget:
        raise PipelineError(f"Monte Carlo: {line}; lower montecarlo.workers, tabulate the plants "
                            "(montecarlo.plant_gp.form: grid; an exact plant GP's factor is N x N per worker; a coarser "
                            "spacing shrinks the tables) or raise resources.memory_gb")
    log.info("Monte Carlo: %s", line)
    return need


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
