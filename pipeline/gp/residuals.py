"""The HV's deviation from its ARX + GP model as a time series: standardised one-step residuals and their AR(1) fit.

On every run of a discrepancy frame (eq. 10) the model's one-step error is
``d_j - mu(a_{j-1})`` (the discrepancy minus the GP mean) and its predictive
standard deviation ``sqrt(Sigma(a_{j-1}) + sigma^2)``; their ratio ``z`` is white
noise if the GP's independent-noise model holds.  Real drivers' ``z`` are strongly
autocorrelated.  :func:`ar1` fits ``z_t = rho z_{t-1} + sqrt(1 - rho^2) e_t`` within
runs (the lag-1 autocorrelation of the run-demeaned series, pooled over runs),
with the large-sample interval ``rho +- z_q sqrt((1 - rho^2) / n)`` and the
innovation variance of ``z_t - rho z_{t-1}``.
"""

import numpy as np
from scipy.stats import norm

from pipeline.gp.discrepancy import INPUTS


def standardised_residuals(frame, gp):
    """``{run_id: z}`` of the valid train rows of ``frame`` under the GP ``gp`` (predictive variance with noise)."""
    out = {}
    for run_id, rows in frame[(frame.split == "train") & frame.valid].groupby("run_id"):
        mean, var = gp.predict(rows[list(INPUTS)].to_numpy(), include_noise=True)
        out[run_id] = (rows.d.to_numpy() - mean) / np.sqrt(var)
    return out


def ar1(series, confidence=0.95):
    """AR(1) fit of standardised residual series (a list of arrays, one per run).

    Returns
    -------
    dict
        ``rho`` (pooled lag-1 autocorrelation of the run-demeaned series), ``ci_low``, ``ci_high``,
        ``innovation_variance`` (of ``z_t - rho z_{t-1}``), ``pairs`` (lag-1 pairs), ``runs``.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> z = [0.0]
    >>> for e in rng.standard_normal(20000):
    ...     z.append(0.9 * z[-1] + np.sqrt(1 - 0.81) * e)
    >>> fit = ar1([np.array(z)])
    >>> bool(fit["ci_low"] < 0.9 < fit["ci_high"])
    True
    """
    num = den = 0.0
    pairs, innov, runs = 0, [], 0
    demeaned = []
    for z in series:
        z = np.asarray(z, dtype=float)
        if len(z) < 2:
            continue
        z = z - z.mean()
        num += float(np.sum(z[1:] * z[:-1]))
        den += float(np.sum(z * z))
        pairs += len(z) - 1
        runs += 1
        demeaned.append(z)
    rho = num / den
    for z in demeaned:
        innov.append(z[1:] - rho * z[:-1])
    half = float(norm.ppf(0.5 + confidence / 2)) * np.sqrt(max(1.0 - rho * rho, 0.0) / pairs)
    e = np.concatenate(innov)
    return {"rho": rho, "ci_low": rho - half, "ci_high": rho + half, "confidence": confidence,
            "innovation_variance": float(np.mean(e * e)), "pairs": int(pairs), "runs": int(runs)}
