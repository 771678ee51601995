"""Peak resident memory of this process, measured the way that holds in a fresh child process."""


def proc_kib(path, key):
    """The value of ``key`` (e.g. ``VmHWM``, ``MemAvailable``) in a ``/proc`` file of ``key: N kB`` lines, in KiB.

    ``None`` when the file cannot be read or has no such line (not Linux).
    """
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(key + ":"):
                    return float(line.split()[1])
    except OSError:
        pass
    return None


def peak_rss_bytes():
    """This process's peak resident memory: ``VmHWM`` of ``/proc/self/status``.

    Not ``ru_maxrss``: on Linux that survives ``exec`` and so reports the parent's peak
    in a freshly started child (a worker, a subprocess) that has used less.
    """
    kib = proc_kib("/proc/self/status", "VmHWM")
    if kib is not None:
        return kib * 1024
    import resource

    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


_SETTLED = False


def settle():
    """Once per process: a full garbage collection, then every object alive is moved out of the collector's
    view (:func:`gc.freeze`), so that the full collections of :func:`trim` scan only what was made after.

    Called where a process has imported what it needs (torch, gpytorch, pandas: about 250,000 objects, a
    quarter of a second a full collection) and before its tasks.  Objects frozen are still freed when their
    last reference goes; only a reference cycle among them would stay (at most what was alive at this call).
    """
    import gc

    global _SETTLED
    if not _SETTLED:
        gc.collect()
        gc.freeze()
        _SETTLED = True


def trim():
    """Give freed heap memory back to the system (``malloc_trim``; glibc), after a large task in a worker.

    A pool worker that has trained a GP keeps its freed arenas resident otherwise, which loky reads
    as a leak and answers by restarting the worker (another torch import).  After :func:`settle` its
    collection scans only the objects made since the last ``trim``: what survives a collection here is
    moved out of the collector's view in turn (:func:`gc.freeze`).  A task's first call imports more
    (gpytorch's and scipy's submodules: about 200,000 objects), which every later collection would
    scan again otherwise, 0.13-0.18 s a task on the 100-driver set (docs/benchmarks.md, "Measured once").
    """
    import ctypes
    import gc

    gc.collect()
    if _SETTLED:
        gc.freeze()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass
