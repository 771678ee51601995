"""Independent tasks in this process, in a joblib (loky) process pool or on a Dask cluster.

One mechanism for every stage that has many independent pieces of work: the
Monte-Carlo rollouts (:mod:`pipeline.montecarlo.tasks`) and the per-driver,
per-dataset and leave-out fits of ``identify``.
"""

import os

from pipeline.common.errors import PipelineError

BACKENDS = ("loky", "dask")


def _call(fn, n, item):
    return n, fn(item)


def map_unordered(fn, items, workers, backend="loky", scheduler=None):
    """``(n, fn(items[n]))`` for every item, as each finishes, in this process or on workers.

    Parameters
    ----------
    fn : callable
        A module-level (picklable) function of one item.
    items : iterable
    workers : int
        ``1`` runs in this process, in order.
    backend : {"loky", "dask"}
        ``loky``: a joblib process pool of ``workers``; ``dask``: the scheduler at
        ``scheduler`` or ``$DASK_SCHEDULER_ADDRESS``, else a ``LocalCluster`` of
        ``workers`` worker processes started for the call.
    scheduler : str, optional

    Yields
    ------
    (int, object)
        The item's number and its result.  A caller that stores results by
        number gets the same output whatever order they arrive in.
    """
    if backend not in BACKENDS:
        raise PipelineError(f"backend {backend!r}: use one of {', '.join(BACKENDS)}")
    items = list(items)
    if workers == 1:
        for n, item in enumerate(items):
            yield n, fn(item)
    elif backend == "loky":
        from joblib import Parallel, delayed

        yield from Parallel(n_jobs=workers, backend="loky", return_as="generator_unordered")(
            delayed(_call)(fn, n, item) for n, item in enumerate(items))
    else:
        yield from _dask(fn, items, workers, scheduler)


def _dask(fn, items, workers, scheduler):
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise PipelineError("backend: dask needs `pip install 'dask[distributed]'`; or use backend: loky") from None
    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")
    cluster = None
    if not address:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=40)
        address = cluster.scheduler_address
    try:
        with Client(address) as client:
            futures = client.map(_call, [fn] * len(items), range(len(items)), items, pure=False)
            for fut in as_completed(futures):
                yield fut.result()
                fut.release()
    finally:
        if cluster is not None:
            cluster.close()
