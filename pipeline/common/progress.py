"""Progress bars (tqdm) that the CLI's --quiet switches off.

On a terminal a step shows a live bar; when stderr is a log file (CI, ``nohup``,
a batch job) the same step writes one plain line at most once a minute, so a
long fit or Monte Carlo is visibly alive in the log without flooding it.
"""

import logging
import sys

from tqdm.auto import tqdm

ENABLED = True
#: seconds between two progress lines in a log
LOG_INTERVAL = 60.0

log = logging.getLogger("pipeline.common.progress")


class LogLines(tqdm):
    """A tqdm whose every refresh is one log line (``desc: n/total (pct) elapsed<remaining``), at most one a minute."""

    def __init__(self, *args, **kwargs):
        kwargs.update(mininterval=LOG_INTERVAL, maxinterval=LOG_INTERVAL, miniters=1, leave=False, disable=False)
        super().__init__(*args, file=_Discard(), **kwargs)

    def set_postfix(self, ordered_dict=None, refresh=True, **kwargs):
        """Record the postfix for the next line without writing one (a fit sets it every step)."""
        super().set_postfix(ordered_dict, refresh=False, **kwargs)

    def display(self, msg=None, pos=None):
        if self.n and not self.disable:
            log.info("%s", self.line())
        return True

    def line(self):
        """``train exact: 12/30 it (40 %), 95 s elapsed, about 140 s left``."""
        d = self.format_dict
        text = f"{d.get('prefix') or 'progress'}: {d['n']:,}"
        if d.get("total"):
            text += f"/{d['total']:,} {d.get('unit', 'it')} ({100 * d['n'] / d['total']:.0f} %)"
        else:
            text += f" {d.get('unit', 'it')}"
        text += f", {d['elapsed']:.0f} s elapsed"
        if d.get("total") and d["n"]:
            text += f", about {d['elapsed'] * (d['total'] - d['n']) / d['n']:.0f} s left"
        return text


class _Discard:
    def write(self, _):
        pass

    def flush(self):
        pass


def progress(iterable=None, **kwargs):
    """``tqdm(iterable, **kwargs)``: off under ``--quiet``; a bar on a terminal, a line a minute in a log."""
    if not ENABLED or kwargs.get("disable") is True:
        kwargs["disable"] = True
        return tqdm(iterable, **kwargs)
    if kwargs.get("disable") is None and not _is_terminal():
        kwargs.pop("disable", None)
        return LogLines(iterable, **kwargs)
    kwargs.setdefault("disable", None)
    kwargs.setdefault("leave", False)
    return tqdm(iterable, **kwargs)


def _is_terminal():
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False
