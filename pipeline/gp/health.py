"""Is a fitted GP degenerate?  Its hyperparameters checked against the data it was fitted to.

A maximum-likelihood fit of the SE-kernel GP of eq. (5)-(7) to a discrepancy table can end at an
optimum that predicts nothing it was not shown.  Three signs, each compared with a scale the data
sets (``limits``, params ``gp.health``):

``outputscale``
    the prior variance ``sigma_f^2`` beyond ``max_outputscale_ratio`` times the variance of the
    targets ``y``.  The GP models a discrepancy whose whole spread is ``var(y)``; a prior variance
    many times larger lives on the likelihood's ridge where a large outputscale trades against the
    constant mean (the mean is then not identified and a prediction away from the data swings far).
``lengthscale``
    a lengthscale (any, under ARD) below ``min_lengthscale_ratio`` times the inputs' resolution:
    the median distance between consecutive rows of the discrepancy table's training rows
    (consecutive samples of a run, the finest scale the data resolves; measured on all of them,
    ``limits.resolution``, also when the GP trains on a subset, whose rows lie further apart).
    Shorter, neighbouring samples are uncorrelated and the GP memorises them.
``noise``
    the noise variance below ``min_noise_ratio`` times ``var(y)``: the GP would claim to explain
    all but that share of the one-step discrepancy, which a human driver's variability does not
    allow.

:func:`check` returns the flags; :func:`bounds` the constraints a second fit is held to
(:func:`pipeline.gp.train.fit` refits a flagged fit within them).

Examples
--------
>>> import numpy as np
>>> X = np.c_[np.linspace(0, 10, 50), np.linspace(0, 10, 50)]
>>> y = np.sin(X[:, 0])
>>> check({"outputscale": 500.0, "lengthscale": [2.0], "noise": 0.1}, X, y).flags
['outputscale']
"""

from dataclasses import dataclass, field

import numpy as np

from pipeline.gp.settings import HealthLimits

#: the defaults of params ``gp.health`` (:class:`pipeline.gp.settings.HealthLimits`)
LIMITS = {k: getattr(HealthLimits(), k) for k in ("max_outputscale_ratio", "min_lengthscale_ratio", "min_noise_ratio")}


def resolution(X):
    """The inputs' resolution: the median distance between consecutive rows of ``X`` (rows in run order)."""
    X = np.asarray(X, dtype=float)
    if len(X) < 2:
        return 0.0
    return float(np.median(np.linalg.norm(np.diff(X, axis=0), axis=1)))


@dataclass
class Health:
    """The outcome of :func:`check`.

    Attributes
    ----------
    flags : list of str
        The signs found (``outputscale``, ``lengthscale``, ``noise``); empty for a sound fit.
    values : dict
        The measured ratios and the limits they were compared with.
    """

    flags: list = field(default_factory=list)
    values: dict = field(default_factory=dict)

    @property
    def degenerate(self):
        return bool(self.flags)

    def to_dict(self):
        return {"degenerate": self.degenerate, "flags": list(self.flags), **self.values}


def verdict(record):
    """One line for a fit's record (:func:`pipeline.gp.train.fit`'s ``health``): ``sound``,
    ``degenerate: outputscale`` or ``refitted (outputscale): sound``; what the MLflow tag, the logs and the
    report show."""
    final = "degenerate: " + ", ".join(record["final"]["flags"]) if record["degenerate"] else "sound"
    return f"refitted ({', '.join(record['first']['flags'])}): {final}" if record["refit"] else final


def limits_of(limits):
    """The limits of a :class:`pipeline.gp.settings.HealthLimits` (:data:`LIMITS` for ``None``), as floats."""
    return dict(LIMITS) if limits is None else {k: float(getattr(limits, k)) for k in LIMITS}


def _resolution(X, limits):
    """``limits.resolution`` when the caller measured it on all the training rows, else :func:`resolution` of X."""
    given = None if limits is None else limits.resolution
    return float(given) if given is not None else resolution(X)


def check(hp, X, y, limits=None):
    """The degeneracy flags of a fit.

    Parameters
    ----------
    hp : dict
        ``outputscale``, ``lengthscale`` (float or list), ``noise``
        (:func:`pipeline.gp.train.hyperparameters`).
    X : ndarray (n, d)
        The training inputs, in run order.
    y : ndarray (n,)
        The training targets.
    limits : HealthLimits, optional
        ``gp.health`` (:data:`LIMITS` by default), with ``resolution`` when the inputs' resolution was
        measured on more rows than ``X`` (a subset).

    Returns
    -------
    Health
    """
    lim = limits_of(limits)
    var = max(float(np.var(y)), 1e-12)
    res = _resolution(X, limits)
    ls = float(np.min(np.atleast_1d(hp["lengthscale"])))
    values = {"outputscale_ratio": float(hp["outputscale"]) / var, "noise_ratio": float(hp["noise"]) / var,
              "lengthscale_min": ls, "resolution": res, "target_variance": var, **lim}
    flags = []
    if values["outputscale_ratio"] > lim["max_outputscale_ratio"]:
        flags.append("outputscale")
    if ls < lim["min_lengthscale_ratio"] * res:
        flags.append("lengthscale")
    if values["noise_ratio"] < lim["min_noise_ratio"]:
        flags.append("noise")
    return Health(flags, values)


def bounds(X, y, limits=None):
    """The hyperparameters' bounds of a constrained fit: ``{"outputscale": (0, hi), "lengthscale": lo, "noise": lo}``.

    The limits of :func:`check`, so that a fit held to them cannot carry its flags (the bounds sit
    just inside them)."""
    lim = limits_of(limits)
    var = max(float(np.var(y)), 1e-12)
    return {"outputscale": 0.999 * lim["max_outputscale_ratio"] * var,
            "lengthscale": 1.001 * lim["min_lengthscale_ratio"] * _resolution(X, limits),
            "noise": 1.001 * lim["min_noise_ratio"] * var}
