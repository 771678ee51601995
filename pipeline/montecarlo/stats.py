"""Confidence intervals of the Monte-Carlo metrics.

Proportions (collision rate, probability that the gap stays >= Delta) use the
Clopper-Pearson interval, the exact binomial one: the bounds are quantiles of
beta distributions, ``[B(a/2; k, n-k+1), B(1-a/2; k+1, n-k)]``, which never
undercovers.  Other statistics of the rollouts (means, medians, the 5th
percentile of the minimum gap) use the percentile bootstrap over rollouts
(:func:`scipy.stats.bootstrap`, seeded), which treats each rollout as one
independent draw, so per-step quantities are resampled by whole rollouts.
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


def p5(x, axis=None):
    """5th percentile (linear interpolation), the safety figure of the minimum gap."""
    return np.percentile(x, 5, axis=axis)
