"""Stage ``bench_scale`` (``python -m pipeline bench-scale``): one configuration
(``bench.scale``) of N rollouts with rows streamed to Parquet and the gap
percentiles computed from memory-mapped traces; its wall time and the peak
resident memory of this process and of the workers ->
``reports/metrics/bench_scale.json``.
"""

import tempfile
from pathlib import Path

import numpy as np

from pipeline.common import config
from pipeline.common.atomic import write_json
from pipeline.montecarlo.collector import run_collect
from pipeline.montecarlo.settings import MonteCarlo
from pipeline.montecarlo.tasks import make_tasks


def main(params, rollouts=None):
    """One configuration of many rollouts, streamed: wall time and peak memory (``bench.scale``)."""
    settings = MonteCarlo.from_params(params)
    sc = settings.bench.scale
    n = int(rollouts or sc.rollouts)
    tasks = make_tasks(settings, sc.scenario, sc.plant, sc.controller, n)
    with tempfile.TemporaryDirectory() as tmp:
        rows = Path(tmp) / "rows.parquet"
        c = run_collect(tasks, rows, settings.closed_loop.steps, settings.workers, settings.backend, desc=f"{n} rollouts")
        parquet_bytes = rows.stat().st_size
    frame, seconds, memory = c.frame, c.seconds, c.memory
    out = {"scenario": sc.scenario, "plant": sc.plant, "controller": sc.controller, "rollouts": int(len(frame)),
           "workers": settings.workers, "chunk": settings.chunk, "wall_seconds": seconds,
           "rollouts_per_second": len(frame) / seconds, "peak_rss_main_mb": memory["main_maxrss_kb"] / 1024,
           "peak_rss_workers_mb": [k / 1024 for k in memory["worker_maxrss_kb"]], "rows_parquet_bytes": parquet_bytes,
           "min_gap_p5": float(np.percentile(frame.min_gap, 5)), "collision_rate": float(frame.collision.mean())}
    write_json(config.BENCH_SCALE, out)
    print(f"bench-scale: {out['rollouts']} rollouts in {seconds:.1f} s ({out['rollouts_per_second']:.1f}/s), peak RSS "
          f"main {out['peak_rss_main_mb']:.0f} MB, workers {', '.join(f'{m:.0f}' for m in out['peak_rss_workers_mb'])} MB")
    return out
