"""Confidence intervals of the Monte-Carlo metrics.

Proportions (collision rate, probability that the gap stays >= Delta) use the
Clopper-Pearson interval, the exact binomial one: the bounds are quantiles of
beta distributions, ``[B(a/2; k, n-k+1), B(1-a/2; k+1, n-k)]``, which never
undercovers.  Other statistics of the rollouts (means, medians, the 5th
percentile of the minimum gap) use the percentile bootstrap over rollouts
(:func:`scipy.stats.bootstrap`, seeded), which treats each rollout as one
independent draw, so per-step quantities are resampled by whole rollouts.

References
----------
C. J. Clopper, E. S. Pearson, "The use of confidence or fiducial limits illustrated in the case of the
binomial", Biometrika 26(4) (1934) 404-413.

B. Efron, R. J. Tibshirani, *An Introduction to the Bootstrap*, Chapman & Hall, 1993, ch. 13 (the percentile
interval).
"""

import numpy as np
from scipy import stats


def proportion_ci(k, n, confidence=0.95):
    """Clopper-Pearson interval of a binomial proportion ``k / n``.

    Examples
    --------
    >>> lo, hi = proportion_ci(0, 10)
    >>> round(lo, 4), round(hi, 4)      # hi = 1 - 0.025 ** (1 / 10)
    (0.0, 0.3085)
    """
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="exact")
    return float(ci.low), float(ci.high)


def below_test(k, n, p):
    """One-sided binomial p-value of ``H0: probability >= p`` against ``< p``, given ``k`` of ``n``."""
    return float(stats.binomtest(int(k), int(n), p, alternative="less").pvalue)


def bootstrap_ci(x, statistic=np.mean, confidence=0.95, resamples=2000, seed=0):
    """Percentile-bootstrap interval of ``statistic`` over the samples ``x``.

    A sample with a single distinct value (e.g. no slack used in any rollout)
    has the degenerate interval ``[x, x]``.
    """
    x = np.asarray(x, dtype=float)
    if np.ptp(x) == 0.0:
        v = float(statistic(x))
        return v, v
    res = stats.bootstrap((x,), lambda s, axis: statistic(s, axis=axis), confidence_level=confidence,
                          n_resamples=resamples, method="percentile", random_state=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def estimate(x, statistic=np.mean, **kw):
    """``{"value", "ci_low", "ci_high"}`` of ``statistic`` with :func:`bootstrap_ci`."""
    lo, hi = bootstrap_ci(x, statistic, **kw)
    return {"value": float(statistic(np.asarray(x, dtype=float))), "ci_low": lo, "ci_high": hi}


def cluster_estimate(x, groups, confidence=0.95, resamples=2000, seed=0):
    """The mean of ``x`` with a percentile-bootstrap interval over whole ``groups`` (drivers).

    Each resample draws as many groups as there are, with replacement, and takes the mean over all the
    samples of the drawn groups: the interval is over drivers, not over rollouts of the same drivers,
    so with few drivers it is wide (three drivers give at most ten distinct resamples).

    Examples
    --------
    >>> e = cluster_estimate([1.0, 1.0, 0.0, 0.0], ["a", "a", "b", "b"], resamples=200)
    >>> e["value"], e["ci_low"], e["ci_high"], e["groups"]
    (0.5, 0.0, 1.0, 2)
    """
    x, groups = np.asarray(x, dtype=float), np.asarray(groups)
    names, inverse = np.unique(groups, return_inverse=True)
    sums, counts = np.bincount(inverse, weights=x), np.bincount(inverse)
    rng = np.random.default_rng(seed)
    pick = rng.integers(len(names), size=(int(resamples), len(names)))
    means = sums[pick].sum(axis=1) / counts[pick].sum(axis=1)
    a = (1.0 - confidence) / 2.0
    return {"value": float(x.mean()), "ci_low": float(np.quantile(means, a)), "ci_high": float(np.quantile(means, 1 - a)),
            "groups": int(len(names))}


def p5(x, axis=None):
    """5th percentile (linear interpolation), the safety figure of the minimum gap."""
    return np.percentile(x, 5, axis=axis)
