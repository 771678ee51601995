"""Scoring helpers shared by the evaluation stages."""

import numpy as np


def rmse(pred, meas, mask=None):
    """Root-mean-square error over the samples where ``mask`` is true (all by default)."""
    e = np.asarray(pred, dtype=float) - np.asarray(meas, dtype=float)
    if mask is not None:
        e = e[np.asarray(mask, dtype=bool)]
    return float(np.sqrt(np.mean(e**2)))
