"""Command/stage ``bench-montecarlo``: Monte-Carlo throughput with 1 and 2 workers -> reports/metrics/bench_montecarlo.json.

The same ``bench.rollouts`` rollouts (one scenario, plant and controller of
``montecarlo.bench``) are run ``bench.repeats`` times with each worker count;
each timing covers the whole call (pool start-up included; loky keeps its
workers between calls, so later repeats reuse them).  Medians of rollouts per
second and their ratio are reported, with a check that every worker count
returned the same rollouts.
"""

import dataclasses
import os
import platform

import numpy as np

from pipeline import config
from pipeline.atomic import write_json
from pipeline.stages.montecarlo import collect, execute, make_tasks


def main(params):
    mc = config.section(params, "montecarlo")
    b = mc["bench"]
    out = {"scenario": b["scenario"], "plant": b["plant"], "controller": b["controller"], "rollouts": b["rollouts"],
           "repeats": b["repeats"], "cpu_count": os.cpu_count(), "python": platform.python_version(), "workers": {}}
    min_gaps = []
    for w in b["workers"]:
        rates = []
        for _ in range(b["repeats"]):
            # one task per rollout, so every worker count can balance the load
            tasks = [dataclasses.replace(t, indices=(i,))
                     for t in make_tasks(params, b["scenario"], b["plant"], b["controller"], b["rollouts"])
                     for i in t.indices]
            results, seconds = execute(tasks, w, mc["backend"], desc=f"bench {w} worker(s)")
            frame, _ = collect(tasks, results)
            rates.append(len(frame) / seconds)
            min_gaps.append(frame.min_gap.to_numpy())
        out["workers"][str(w)] = {"rollouts_per_second_median": float(np.median(rates)), "all": rates}
    out["identical_results"] = all(np.array_equal(g, min_gaps[0]) for g in min_gaps)
    ws = [str(w) for w in b["workers"]]
    if len(ws) > 1:
        out["speedup"] = out["workers"][ws[-1]]["rollouts_per_second_median"] / out["workers"][ws[0]]["rollouts_per_second_median"]
    write_json(config.BENCH_MONTECARLO, out)
    return out

