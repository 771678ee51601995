"""Replay a recorded closed loop: feed a controller the recorded states and compare its first control with the recorded one.

The published nominal run (``../shared/reference/README.md``) records, for steps
``k = 0..K-1``, the AV positions and velocities at ``k`` (rows ``0..K``), the HV
position at ``k`` and the HV velocity at ``k + 1``, and the control applied at
``k``.  :func:`recorded_measurements` rebuilds what the controller saw at each
step -- the AV states, the HV position and velocity at ``k``, the HV velocities at
``k-1..k-4`` and the last AV's at ``k-1..k-4`` (zero before the start) -- and
:func:`replay` solves the controller on them in order (each step warm-started from
its own previous solution, as in a closed loop).
"""

import numpy as np

from pipeline.mpc.measurement import Measurement, Measurements


def recorded_measurements(p_av, v_av, p_h, v_h_next, v_ref):
    """The :class:`Measurement` of every recorded step.

    Parameters
    ----------
    p_av, v_av : array_like (K + 1, n_av)
        AV positions and velocities at ``k = 0..K``.
    p_h : array_like (K + 1,)
        HV position at ``k``.
    v_h_next : array_like (K,)
        HV velocity at ``k + 1`` (so at ``k`` it is 0 for ``k = 0`` and ``v_h_next[k - 1]`` after).
    v_ref : array_like (K, N)
        The lead reference over the horizon at each step.
    """
    p_av, v_av = np.asarray(p_av, dtype=float), np.asarray(v_av, dtype=float)
    p_h = np.asarray(p_h, dtype=float).ravel()
    vh = np.concatenate([[0.0], np.asarray(v_h_next, dtype=float).ravel()])      # HV velocity at k = 0..K
    vl = v_av[:, -1]
    K = len(vh) - 1

    def past(x, k, j):
        return x[k - j] if k - j >= 0 else 0.0

    return [Measurement(v_av=v_av[k].copy(), p_av=p_av[k].copy(), p_h=float(p_h[k]),
                        vh_hist=np.array([past(vh, k, j) for j in range(5)]),
                        vl_hist=np.array([past(vl, k, j) for j in range(1, 5)]), v_ref=np.asarray(v_ref[k], dtype=float))
            for k in range(K)]


def replay(controller, measurements):
    """The controller's first control at every recorded step, in order; ``(K, n_av)``."""
    controller.reset(1)
    return np.array([controller.solve(Measurements.stack([m]))[0][0] for m in measurements])


def agreement(controls, recorded, tolerance=0.01):
    """Per-step largest |control - recorded| and the summary the replay reports."""
    diff = np.abs(np.asarray(controls) - np.asarray(recorded)).max(axis=1)
    bad = np.flatnonzero(diff > tolerance)
    return diff, {"steps": int(len(diff)), "within_tolerance": int(len(diff) - len(bad)), "tolerance": tolerance,
                  "median_abs_difference": float(np.median(diff)), "max_abs_difference": float(diff.max()),
                  "steps_outside": [int(k) for k in bad]}
