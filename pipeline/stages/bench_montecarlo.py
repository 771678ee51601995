"""Command/stage ``bench-montecarlo``: Monte-Carlo throughput -> reports/metrics/bench_montecarlo.json.

The same ``bench.rollouts`` rollouts of one scenario and plant are run
``bench.repeats`` times with each worker count of ``bench.workers`` (the
controller of ``bench.controller``), and once per controller in this process.
Each timing covers the whole call; a first untimed call per worker count
starts the pool (loky keeps its workers between calls), so the figures are
the steady throughput a long study sees.  Medians of rollouts per second,
their ratio, and a check that every run returned the same rollouts are
reported.

``bench-montecarlo --scale N`` (stage ``bench_scale``): one configuration
(``bench.scale``) of N rollouts with rows streamed to Parquet and the gap
percentiles computed from memory-mapped traces; its wall time and the peak
resident memory of this process and of the workers ->
``reports/metrics/bench_scale.json``.
"""

import os
import platform
import tempfile
from pathlib import Path

import numpy as np

from pipeline import config
from pipeline.atomic import write_json
from pipeline.distribute import make_tasks, run_collect


def _steps(params):
    return int(round(config.section(params, "mpc", "duration") / params["sample_time"]))


def _timed(params, tasks, workers, backend, desc):
    with tempfile.TemporaryDirectory() as tmp:
        c = run_collect(tasks, Path(tmp) / "rows.parquet", _steps(params), workers, backend, desc=desc)
    return c.frame, c.seconds, c.memory


def main(params):
    mc = config.section(params, "montecarlo")
    b = mc["bench"]
    out = {"scenario": b["scenario"], "plant": b["plant"], "controller": b["controller"], "rollouts": b["rollouts"],
           "repeats": b["repeats"], "chunk": mc["chunk"], "cpu_count": os.cpu_count(),
           "python": platform.python_version(), "backend": mc["backend"], "workers": {}, "controllers": {}}
    tasks = make_tasks(params, b["scenario"], b["plant"], b["controller"], b["rollouts"])
    min_gaps = []
    for w in b["workers"]:
        _timed(params, tasks, w, mc["backend"], f"bench warm-up {w} worker(s)")
        rates = []
        for _ in range(b["repeats"]):
            frame, seconds, _ = _timed(params, tasks, w, mc["backend"], f"bench {w} worker(s)")
            rates.append(len(frame) / seconds)
            min_gaps.append(frame.min_gap.to_numpy())
        out["workers"][str(w)] = {"rollouts_per_second_median": float(np.median(rates)), "all": rates}
    out["identical_results"] = all(np.array_equal(g, min_gaps[0]) for g in min_gaps)
    ws = [str(w) for w in b["workers"]]
    if len(ws) > 1:
        out["speedup"] = out["workers"][ws[-1]]["rollouts_per_second_median"] / out["workers"][ws[0]]["rollouts_per_second_median"]
    for controller in mc["controllers"]:
        ctasks = make_tasks(params, b["scenario"], b["plant"], controller, b["rollouts"])
        _timed(params, ctasks[:1], 1, mc["backend"], f"bench warm-up {controller}")
        rates = [len(f) / s for f, s, _ in (_timed(params, ctasks, 1, mc["backend"], f"bench {controller}")
                                            for _ in range(b["repeats"]))]
        out["controllers"][controller] = {"rollouts_per_second_median_1_worker": float(np.median(rates)), "all": rates}
    write_json(config.BENCH_MONTECARLO, out)
    print("bench-montecarlo: " + ", ".join(f"{w} worker(s) {v['rollouts_per_second_median']:.1f} rollouts/s"
                                           for w, v in out["workers"].items())
          + "; 1 worker per controller: " + ", ".join(f"{c} {v['rollouts_per_second_median_1_worker']:.1f}"
                                                      for c, v in out["controllers"].items()))
    return out


def main_scale(params, rollouts=None):
    """One configuration of many rollouts, streamed: wall time and peak memory (``bench.scale``)."""
    mc = config.section(params, "montecarlo")
    sc = mc["bench"]["scale"]
    n = int(rollouts or sc["rollouts"])
    tasks = make_tasks(params, sc["scenario"], sc["plant"], sc["controller"], n)
    with tempfile.TemporaryDirectory() as tmp:
        rows = Path(tmp) / "rows.parquet"
        c = run_collect(tasks, rows, _steps(params), mc["workers"], mc["backend"], desc=f"{n} rollouts")
        parquet_bytes = rows.stat().st_size
    frame, seconds, memory = c.frame, c.seconds, c.memory
    out = {"scenario": sc["scenario"], "plant": sc["plant"], "controller": sc["controller"], "rollouts": int(len(frame)),
           "workers": mc["workers"], "chunk": mc["chunk"], "wall_seconds": seconds,
           "rollouts_per_second": len(frame) / seconds, "peak_rss_main_mb": memory["main_maxrss_kb"] / 1024,
           "peak_rss_workers_mb": [k / 1024 for k in memory["worker_maxrss_kb"]], "rows_parquet_bytes": parquet_bytes,
           "min_gap_p5": float(np.percentile(frame.min_gap, 5)), "collision_rate": float(frame.collision.mean())}
    write_json(config.BENCH_SCALE, out)
    print(f"bench-scale: {out['rollouts']} rollouts in {seconds:.1f} s ({out['rollouts_per_second']:.1f}/s), peak RSS "
          f"main {out['peak_rss_main_mb']:.0f} MB, workers {', '.join(f'{m:.0f}' for m in out['peak_rss_workers_mb'])} MB")
    return out
