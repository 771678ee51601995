"""Scenarios: piecewise-constant reference speeds of the lead AV (paper Sec. 4.2)."""

import numpy as np


def reference_speed(segments, t):
    """Reference at time(s) ``t`` from ``segments = [[t_start, speed], ...]`` (sorted, first at 0)."""
    starts = np.array([s[0] for s in segments], dtype=float)
    speeds = np.array([s[1] for s in segments], dtype=float)
    idx = np.searchsorted(starts, np.asarray(t, dtype=float), side="right") - 1
    return speeds[np.clip(idx, 0, len(speeds) - 1)]
