"""Holding off ``kill`` (SIGTERM) while a few steps that must not be cut in two run.

The command line turns SIGTERM into :class:`pipeline.cli.Terminated`, raised wherever
the main thread is.  A few steps must not be interrupted half-way: renaming a stage's
staged outputs onto their targets (some replaced, others not, would mix two runs) or
starting a server whose process would then be lost.  Inside :func:`held_sigterm` a
SIGTERM is only recorded; it is delivered when the block ends.
"""

import contextlib
import os
import signal
import threading


@contextlib.contextmanager
def held_sigterm():
    """Run the block with SIGTERM held off; one that arrived meanwhile is delivered at the end.

    Outside the main thread (where Python runs no signal handler) the block runs as it is.

    Examples
    --------
    >>> with held_sigterm():
    ...     pass
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: caught.append(frame))
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)
        if caught:
            if callable(previous):
                previous(signal.SIGTERM, caught[0])
            else:   # the default action (or none, if ignored), as if it arrived now
                os.kill(os.getpid(), signal.SIGTERM)
