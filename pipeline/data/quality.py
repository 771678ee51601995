"""Validation of one run: structural errors raise, suspicious values are flagged.

Structural problems (time not strictly increasing, a clock gap longer than
``max_gap``, too few samples, non-finite time, non-finite velocities under the
``keep`` policy) raise :class:`~pipeline.common.errors.DataError`.

Suspicious values are returned as flags ``{run, time, kind, column, value}``:

``speed_negative`` / ``speed_high``
    a velocity below ``speed_min`` or above ``speed_max``;
``accel_high``
    a logged acceleration with magnitude above ``accel_max``;
``velocity_jump``
    a velocity that changes faster than ``accel_max`` between two samples
    (the sample after the jump is flagged), e.g. logdata3_RZ at t = 93.4 s;
``nonfinite``
    NaN or inf in a velocity (only when the policy repairs it).

Reported per run beside the flags (the data-quality report): the raw clock's steps and frame gaps
(:func:`clock`), the follower's standing periods (:func:`standing`) and its largest acceleration.

The ``policy`` acts on flagged samples of the two model signals, ``v_leader``
and ``v_follower`` (acceleration flags and other channels are reported only):

``keep``
    values unchanged (NaN/inf is then an error);
``interpolate``
    flagged samples replaced by linear interpolation in time between the
    nearest unflagged samples;
``mask``
    repaired as for ``interpolate`` so simulations stay defined, and marked
    ``valid = False`` so that averaging, scoring and GP training skip them.
"""

import numpy as np

from pipeline.common.errors import DataError

MODEL_SIGNALS = ("v_leader", "v_follower")
POLICIES = ("keep", "interpolate", "mask")
#: a clock step longer than this many median steps is a frame gap (reported, :func:`clock`)
FRAME_GAP_FACTOR = 1.5
#: the follower stands when slower than this (m/s) for at least STANDING_SECONDS (reported, :func:`standing`)
STANDING_SPEED = 0.1
STANDING_SECONDS = 1.0


def check_structure(run, max_gap, min_samples=10):
    """Raise :class:`DataError` for structural problems of a :class:`RawRun`."""
    t = run.frame["time"].to_numpy()
    where = dict(path=run.source, run=run.run_id)
    if len(t) < min_samples:
        raise DataError(problem=f"only {len(t)} samples, need at least {min_samples}", **where)
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise DataError(problem=f"non-finite time at row {i + 1}", **where)
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0])
        raise DataError(problem=f"time not increasing at row {i + 2} (t = {t[i]:.3f} s then {t[i + 1]:.3f} s)", **where)
    if np.any(dt > max_gap):
        i = int(np.argmax(dt))
        raise DataError(problem=f"time gap of {dt[i]:.3f} s after t = {t[i]:.3f} s exceeds max_gap = {max_gap} s", **where)


def find_flags(run, speed_min, speed_max, accel_max):
    """Suspicious samples of a structurally valid run (see module doc)."""
    f = run.frame
    t = f["time"].to_numpy()
    flags = []

    def add(mask, kind, col, values):
        for i in np.flatnonzero(mask):
            v = values[i]
            flags.append({"run": run.run_id, "time": round(float(t[i]), 4), "kind": kind, "column": col,
                          "value": None if not np.isfinite(v) else round(float(v), 4)})

    for col in f.columns:
        x = f[col].to_numpy()
        if col.startswith("v_"):
            finite = np.isfinite(x)
            add(~finite, "nonfinite", col, x)
            with np.errstate(invalid="ignore"):
                add(finite & (x < speed_min), "speed_negative", col, x)
                add(finite & (x > speed_max), "speed_high", col, x)
                rate = np.concatenate([[0.0], np.abs(np.diff(x)) / np.diff(t)])
                add(np.isfinite(rate) & (rate > accel_max), "velocity_jump", col, x)
        elif col.startswith("a_"):
            with np.errstate(invalid="ignore"):
                add(np.isfinite(x) & (np.abs(x) > accel_max), "accel_high", col, x)
    return flags


def clock(run, factor=FRAME_GAP_FACTOR):
    """The run's raw clock: its median and largest step (s) and its frame gaps, the steps longer than ``factor``
    times the median (samples the logger dropped; ``max_gap`` refuses the long ones, :func:`check_structure`)."""
    dt = np.diff(run.frame["time"].to_numpy())
    med = float(np.median(dt))
    return {"step_median": round(med, 6), "step_max": round(float(dt.max()), 6),
            "frame_gaps": int(np.sum(dt > factor * med))}


def standing(t, v, speed=STANDING_SPEED, at_least=STANDING_SECONDS):
    """The standing periods of a speed trace on a uniform grid: spans of ``v < speed`` lasting ``at_least`` s or more.

    Returns ``{"periods", "seconds"}``: how many and their total duration.

    Examples
    --------
    >>> t = np.arange(100) * 0.1
    >>> standing(t, np.r_[np.full(20, 5.0), np.zeros(30), np.full(45, 5.0), np.zeros(5)])   # 3 s, and 0.5 s
    {'periods': 1, 'seconds': 3.0}
    """
    still = np.asarray(v) < speed
    edges = np.flatnonzero(np.diff(np.r_[0, still.astype(int), 0]))
    step = float(t[1] - t[0]) if len(t) > 1 else 0.0
    spans = [(b - a) * step for a, b in zip(edges[::2], edges[1::2])]
    long = [s for s in spans if s >= at_least - 1e-9]
    return {"periods": len(long), "seconds": round(float(sum(long)), 3)}


def apply_policy(run, flags, policy):
    """Apply the quality policy; return ``(frame, valid)`` with ``valid`` a bool array.

    Raises
    ------
    DataError
        Non-finite model velocities under ``keep``, or nothing left to interpolate from.
    """
    if policy not in POLICIES:
        raise DataError(run.source, f"unknown quality policy {policy!r}; use one of {', '.join(POLICIES)}", run=run.run_id)
    frame = run.frame.copy()
    t = frame["time"].to_numpy()
    valid = np.ones(len(t), dtype=bool)
    for col in MODEL_SIGNALS:
        x = frame[col].to_numpy().copy()
        bad = ~np.isfinite(x)
        if policy == "keep":
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise DataError(run.source, f"non-finite {col} at t = {t[i]:.3f} s (policy 'keep' cannot repair it; "
                                "set ingest.quality.policy to 'interpolate' or 'mask')", run=run.run_id)
            continue
        flagged_times = {fl["time"] for fl in flags if fl["column"] == col and fl["kind"] != "accel_high"}
        bad |= np.isin(np.round(t, 4), list(flagged_times))
        if bad.all():
            raise DataError(run.source, f"every {col} sample is flagged; nothing to interpolate from", run=run.run_id)
        if bad.any():
            x[bad] = np.interp(t[bad], t[~bad], x[~bad])
            frame[col] = x
            if policy == "mask":
                valid &= ~bad
    # Non-model velocities: non-finite values are interpolated whatever the policy,
    # since they are never used for fitting.
    for col in frame.columns:
        if (col.startswith(("v_", "a_", "p_")) and col not in MODEL_SIGNALS) or col == "pedal":
            x = frame[col].to_numpy().copy()
            bad = ~np.isfinite(x)
            if bad.any() and not bad.all():
                x[bad] = np.interp(t[bad], t[~bad], x[~bad])
                frame[col] = x
    return frame, valid


def resample(frame, valid, dt):
    """Linear interpolation of every signal onto ``0, dt, 2 dt, ...`` from the run's start.

    Returns
    -------
    frame : DataFrame
        ``time`` restarted at 0 on the uniform grid, other columns interpolated.
    valid : ndarray of bool
        A grid sample is valid when both raw samples around it are.
    """
    t = frame["time"].to_numpy()
    t = t - t[0]
    n = int(np.floor(t[-1] / dt + 1e-9)) + 1
    grid = np.arange(n) * dt
    out = {"time": grid}
    for col in frame.columns:
        if col != "time":
            out[col] = np.interp(grid, t, frame[col].to_numpy())
    v = np.interp(grid, t, valid.astype(float)) > 1.0 - 1e-9
    return type(frame)(out), v
