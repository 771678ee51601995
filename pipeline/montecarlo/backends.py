"""Where a Monte-Carlo task runs: in this process, in a joblib (loky) pool or on a Dask cluster.

:func:`execute` hands each :class:`~pipeline.montecarlo.tasks.TaskResult` to a callback as it
arrives, in any order; a rollout's numbers do not depend on the backend
(``tests/test_distribute.py`` compares them bit for bit).
"""

import time

from pipeline.common.errors import PipelineError
from pipeline.common.pool import BACKENDS, map_unordered
from pipeline.common.progress import progress
from pipeline.montecarlo.tasks import run_task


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
