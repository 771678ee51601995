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
