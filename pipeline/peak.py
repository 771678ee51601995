"""Peak resident memory of this process, measured the way that holds in a fresh child process."""


def peak_rss_bytes():
    """This process's peak resident memory: ``VmHWM`` of ``/proc/self/status``.

    Not ``ru_maxrss``: on Linux that survives ``exec`` and so reports the parent's peak
    in a freshly started child (a worker, a subprocess) that has used less.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    import resource

    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def trim():
    """Give freed heap memory back to the system (``malloc_trim``; glibc), after a large task in a worker.

    A pool worker that has trained a GP keeps its freed arenas resident otherwise, which loky reads
    as a leak and answers by restarting the worker (another torch import).
    """
    import ctypes
    import gc

    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass
