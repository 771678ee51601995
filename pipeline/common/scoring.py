"""Scoring helpers shared by the identification and evaluation code."""

import numpy as np


def rms(residuals):
    """Root mean square of a residual array."""
    e = np.asarray(residuals, dtype=float)
    return float(np.sqrt(np.mean(e**2)))


def rmse(pred, meas, mask=None):
    """Root-mean-square error over the samples where ``mask`` is true (all by default)."""
    e = np.asarray(pred, dtype=float) - np.asarray(meas, dtype=float)
    if mask is not None:
        e = e[np.asarray(mask, dtype=bool)]
    return rms(e)
