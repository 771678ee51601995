"""Independent tasks in this process, in a joblib (loky) process pool or on a Dask cluster.

One mechanism for every stage that has many independent pieces of work: the
Monte-Carlo rollouts (:mod:`pipeline.montecarlo.tasks`) and the per-driver,
per-dataset and leave-out fits of ``identify``.
"""

import os
import re
import warnings

from pipeline.common.errors import PipelineError

BACKENDS = ("loky", "dask")


def _call(fn, n, item):
    return n, fn(item)


def keep_workers():
    """Switch off loky's leak guard in this worker (run as the pool's initializer).

    loky restarts a worker whose memory has grown by more than 300 MB since its
    first task, taking the growth for a leak.  Here growth is by design: a
    Monte-Carlo worker keeps the plants and controllers it has built
    (:mod:`pipeline.montecarlo.tasks`), on the 100-driver set about 400 tabulated
    GPs; restarted, it imports torch and CasADi again and reloads every table,
    which made the large Monte Carlo several times slower (py-spy showed the
    restarts' imports and ``GriddedGP.load``; docs/benchmarks.md, "Measured once").
    Memory is budgeted by the stages themselves (:mod:`pipeline.gp.sizing`).
    """
    import sys

    from joblib.externals.loky import process_executor

    process_executor._MAX_MEMORY_LEAK_SIZE = sys.maxsize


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
        from joblib import Parallel, delayed, parallel_config
        from joblib.externals.loky.process_executor import TerminatedWorkerError

        try:
            with parallel_config(backend="loky", initializer=keep_workers):
                results = Parallel(n_jobs=workers, return_as="generator_unordered")(
                    delayed(_call)(fn, n, item) for n, item in enumerate(items))
                try:
                    for result in results:
                        yield result
                finally:   # the caller stopped early (an error, Ctrl-C, kill): the tasks still running are
                    with warnings.catch_warnings():   # cancelled, without joblib's warning that they were
                        warnings.simplefilter("ignore")
                        results.close()
        except TerminatedWorkerError as exc:
            raise PipelineError(f"a worker process of {fn.__module__}.{fn.__name__} {_lost_worker(str(exc))}") from exc
    else:
        yield from _dask(fn, items, workers, scheduler)


def _lost_worker(report):
    """Why loky's worker ended, from the exit codes in its report: killed (SIGKILL: another process or the
    kernel's out-of-memory killer) or crashed (another signal or exit code: a fault in compiled code)."""
    codes = re.search(r"exit codes of the workers are (\{[^}]*\})", report)
    codes = codes.group(1) if codes and codes.group(1) != "{}" else None
    memory = "resources.memory_gb, fewer workers; docs/scaling.md"
    if codes is None:
        return (f"ended with no exit code reported: killed by another process or for lack of memory ({memory}), "
                "or crashed")
    if "SIGKILL" in codes:
        return f"was killed (exit codes {codes}): by another process, or for lack of memory ({memory})"
    return (f"crashed (exit codes {codes}): a fault in compiled code or a signal from another process; "
            "-v shows loky's report")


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
