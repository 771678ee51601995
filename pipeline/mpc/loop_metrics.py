"""What a closed loop achieved: gaps, safety, efficiency and solver figures, and how its predictions met the realised HV positions.

Every figure is computed from a record of :func:`pipeline.mpc.engine.run` (or :func:`~pipeline.mpc.engine.run_one`).
"""

import numpy as np


def calibration(rec, z, start=0):
    """How the predicted HV positions of a :func:`run` record (``keep_predictions``) met the realised ones.

    For every horizon stage i = 1..N, over the predictions made from step ``start`` on whose realised position
    is known: their number, how many fell inside ``mean +- z sd``, how many beyond ``mean + z sd`` (the HV
    farther ahead than the chance constraint allowed for), and the sum of squared errors (m^2).
    Returns ``(4, N)``.
    """
    mu, sd = rec["pred_mu"], rec["pred_sd"]
    B, steps, N = mu.shape
    ph = np.concatenate([rec["ph"], rec["final"]["p_h"][:, None]], axis=1)     # positions at k = 0..steps
    out = np.zeros((4, N))
    for i in range(N):
        k = np.arange(start, steps - i)            # predictions made at k of the position at k + i + 1
        err = ph[:, k + i + 1] - mu[:, k, i]
        band = z * sd[:, k, i]
        out[:, i] = (err.size, np.sum(np.abs(err) <= band), np.sum(err > band), np.sum(np.ascontiguousarray(err)**2))
    return out


def gaps(rec):
    """HV to last-AV gap (B, steps) and the AV-AV gaps (B, steps, n_av - 1) of a :func:`run` record."""
    p = rec["p_av"]
    return p[..., -1] - rec["ph"], p[..., :-1] - p[..., 1:]


def metrics(rec, exclude_start=5.0):
    """Safety, efficiency and solver figures of one closed loop (:func:`run_one` record)."""
    t = rec["t"]
    gap_hv, gaps_av = gaps(rec)
    late = t >= exclude_start
    out = {
        "final_position_av": [round(float(x), 4) for x in rec["final"]["p_av"]],
        "final_position_hv": round(float(rec["final"]["p_h"]), 4),
        "min_gap_hv_av_after_5s": float(gap_hv[late].min()),
        "min_gap_hv_av": float(gap_hv.min()),
    }
    if rec["n_av"] > 1:
        out["min_gap_av_av"] = float(gaps_av.min())
        out["min_gap_av_av_after_5s"] = float(gaps_av[late].min())
    else:
        out["min_gap_av_av"] = None
        out["min_gap_av_av_after_5s"] = None
    out["collision"] = bool(gap_hv.min() <= 0.0 or (out["min_gap_av_av"] is not None and out["min_gap_av_av"] <= 0.0))
    ms = 1e3 * rec["solve_s"]
    out.update({
        "slack_total": float(rec["slack_sum"].sum()), "slack_max": float(rec["slack_max"].max()),
        "steps_with_slack": int((rec["slack_max"] > 1e-6).sum()),
        "solve_ms_median": float(np.median(ms)), "solve_ms_p95": float(np.percentile(ms, 95)), "solve_ms_max": float(ms.max()),
        "iterations_median": float(np.median(rec["iterations"])), "iterations_max": int(rec["iterations"].max()),
        "solver_failures": int((~rec["success"].astype(bool)).sum()), "ipopt_fallbacks": int(rec["fallback"].sum()),
        "steps": int(len(t)),
    })
    return out
