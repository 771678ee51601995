"""Holding off Ctrl-C and ``kill`` while a few steps that must not be cut in two run.

The command line turns SIGTERM into :class:`pipeline.cli.Terminated` and SIGINT into
``KeyboardInterrupt``, raised wherever the main thread is.  A few steps must not be
interrupted half-way: renaming a stage's staged outputs onto their targets (some
replaced, others not, would mix two runs), removing them, or starting a server whose
process would then be lost.  Inside :func:`held_stops` such a signal is only recorded;
it is delivered when the block ends.
"""

import contextlib
import os
import signal
import threading

#: the signals held: Ctrl-C and ``kill``
STOPS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def held_stops():
    """Run the block with Ctrl-C (SIGINT) and ``kill`` (SIGTERM) held off; the first that arrived is delivered at
    its end, to the handler that was there before.

    Outside the main thread (where Python runs no signal handler) the block runs as it is, and so does a signal
    whose handler was installed from C (Python cannot put it back).

    Examples
    --------
    >>> with held_stops():
    ...     pass
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = {}
    for signum in STOPS:
        if signal.getsignal(signum) is not None:
            previous[signum] = signal.signal(signum, lambda s, frame: caught.append((s, frame)))
    try:
        yield
    finally:
        try:
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        finally:
            if caught:
                signum, frame = caught[0]
                if callable(previous[signum]):
                    previous[signum](signum, frame)
                else:   # the default action (or none, if ignored), as if it arrived now
                    os.kill(os.getpid(), signum)
