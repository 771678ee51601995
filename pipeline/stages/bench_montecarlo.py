"""Command/stage ``bench-montecarlo``: Monte-Carlo throughput -> reports/metrics/bench_montecarlo.json.

The same ``bench.rollouts`` rollouts of one scenario and plant are run
``bench.repeats`` times with each worker count of ``bench.workers`` (the
controller of ``bench.controller``), and once per controller in this process.
Each timing covers the whole call; a first untimed call per worker count
starts the pool (loky keeps its workers between calls), so the figures are
the steady throughput a long study sees.  Medians of rollouts per second,
their ratio, and a check that every run returned the same rollouts are
reported.

The many-rollout run of one configuration is the stage ``bench_scale`` (:mod:`pipeline.stages.bench_scale`).
"""

import os
import platform
import tempfile
from pathlib import Path

import numpy as np

from pipeline.common import config
from pipeline.common.atomic import write_json
from pipeline.montecarlo.collector import run_collect
from pipeline.montecarlo.settings import MonteCarlo
from pipeline.montecarlo.tasks import make_tasks


def _timed(steps, tasks, workers, backend, desc):
    with tempfile.TemporaryDirectory() as tmp:
        c = run_collect(tasks, Path(tmp) / "rows.parquet", steps, workers, backend, desc=desc)
    return c.frame, c.seconds, c.memory


def main(params):
    settings = MonteCarlo.from_params(params)
    steps, backend = settings.closed_loop.steps, settings.backend
    b = settings.bench
    out = {"scenario": b.scenario, "plant": b.plant, "controller": b.controller, "rollouts": b.rollouts,
           "repeats": b.repeats, "chunk": settings.chunk, "cpu_count": os.cpu_count(),
           "python": platform.python_version(), "backend": backend, "workers": {}, "controllers": {}}
    tasks = make_tasks(settings, b.scenario, b.plant, b.controller, b.rollouts)
    min_gaps = []
    for w in b.workers:
        _timed(steps, tasks, w, backend, f"bench warm-up {w} worker(s)")
        rates = []
        for _ in range(b.repeats):
            frame, seconds, _ = _timed(steps, tasks, w, backend, f"bench {w} worker(s)")
            rates.append(len(frame) / seconds)
            min_gaps.append(frame.min_gap.to_numpy())
        out["workers"][str(w)] = {"rollouts_per_second_median": float(np.median(rates)), "all": rates}
    out["identical_results"] = all(np.array_equal(g, min_gaps[0]) for g in min_gaps)
    ws = [str(w) for w in b.workers]
    if len(ws) > 1:
        out["speedup"] = out["workers"][ws[-1]]["rollouts_per_second_median"] / out["workers"][ws[0]]["rollouts_per_second_median"]
    for controller in settings.controllers:
        ctasks = make_tasks(settings, b.scenario, b.plant, controller, b.rollouts)
        _timed(steps, ctasks[:1], 1, backend, f"bench warm-up {controller}")
        rates = [len(f) / s for f, s, _ in (_timed(steps, ctasks, 1, backend, f"bench {controller}")
                                            for _ in range(b.repeats))]
        out["controllers"][controller] = {"rollouts_per_second_median_1_worker": float(np.median(rates)), "all": rates}
    write_json(config.BENCH_MONTECARLO, out)
    print("bench-montecarlo: " + ", ".join(f"{w} worker(s) {v['rollouts_per_second_median']:.1f} rollouts/s"
                                           for w, v in out["workers"].items())
          + "; 1 worker per controller: " + ", ".join(f"{c} {v['rollouts_per_second_median_1_worker']:.1f}"
                                                      for c, v in out["controllers"].items()))
    return out
