"""The Monte-Carlo workers' memory, known before they start: a process plus every GP it keeps.
"""

import json
import logging
from pathlib import Path

from pipeline.common.errors import PipelineError
from pipeline.gp import memory
from pipeline.montecarlo.tasks import gp_kept, gp_key

log = logging.getLogger(__name__)


def worker_bytes(tasks):
    """Peak bytes of one worker that runs ``tasks``: a process plus every GP it loads and keeps.

    A worker caches each GP it meets (plant and controller, one per fold), as
    :func:`gp_kept` says: a plant on a grid keeps the table (twice its file: the
    values and the spline coefficients), an exact GP its ``N x N`` factor; the
    rollouts' state is small.
    """
    held, seen = {}, set()
    for t in tasks:
        for m, grid in [(p, True) for p in dict.fromkeys(t.rollout_plants)] + [(t.controller_model, False)]:
            if m is None or not m.gp_dir or gp_key(m, grid) in seen:
                continue
            seen.add(gp_key(m, grid))     # many tasks share a model: read its files once
            table, with_gp = gp_kept(m, grid)
            if table:
                held[("grid", table)] = 2 * Path(table).stat().st_size
            if with_gp:
                meta = json.loads((Path(m.gp_dir) / "portable.json").read_text())
                held[("gp", m.gp_dir)] = memory.exported_bytes(meta["variant"], meta.get("n_support", 0),
                                                             m=meta.get("n_support", 0))
    return memory.PROCESS_BYTES + sum(held.values()), len(held)


def check_memory(tasks, workers, budget):
    """One log line with the workers' memory; :class:`PipelineError` when it exceeds ``budget`` bytes."""
    per, n_gps = worker_bytes(tasks)
    procs = max(int(workers), 1)
    need = per * procs
    line = (f"{sum(len(t.indices) for t in tasks):,} rollouts on {procs} worker(s); {n_gps} GPs per worker, "
            f"about {memory.gib(per):.2f} GiB each, {memory.gib(need):.2f} GiB of a {memory.gib(budget):.1f} GiB budget")
    if need > budget:
        raise PipelineError(f"Monte Carlo: {line}; lower montecarlo.workers, tabulate the plants "
                            "(montecarlo.plant_gp.form: grid; an exact plant GP's factor is N x N per worker; a coarser "
                            "spacing shrinks the tables) or raise resources.memory_gb")
    log.info("Monte Carlo: %s", line)
    return need
