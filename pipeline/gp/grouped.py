"""How well a fitted GP predicts drivers it was not conditioned on: grouped (leave-drivers-out) scores.

The hold-out runs of a dataset may come from the training drivers (G1: three drivers, each in train and
test); a GP that learnt the fine structure of its drivers scores well there and badly on a new driver.
:func:`grouped_scores` measures the second: the training rows are split into folds of whole drivers,
and each fold is predicted by the variant's predictor conditioned on the other folds' rows, with the
fitted hyperparameters fixed (so the score costs a solve per fold, not a training):

``exact``
    the exact posterior (eq. 7) given the other folds' rows;
``sparse`` and ``svgp``
    the SGPR (Titsias) posterior on the variant's inducing points given the other folds' rows (for
    ``svgp`` the Gaussian ``q(u)`` that is optimal for those rows, in place of its stochastic one).

The score of a fold is the one-step RMSE of the discrepancy (eq. 9b's error on the fold's rows) and
the mean negative log predictive density (latent + noise variance); :func:`choose` picks the variant
with the lowest mean RMSE over folds among the fits that are not degenerate (:mod:`pipeline.gp.health`).
The hyperparameters were fitted with every training driver, the held-out fold's too, so the score is
mildly optimistic for every variant alike; it ranks them, it does not replace the test runs' scores.

Examples
--------
>>> import numpy as np
>>> X = np.c_[np.linspace(0, 10, 60), np.linspace(1, 11, 60)]
>>> y = np.sin(X[:, 0])
>>> hp = {"outputscale": 1.0, "lengthscale": [2.0], "noise": 0.01, "mean_constant": 0.0}
>>> s = grouped_scores("exact", hp, X, y, np.repeat(["a", "b", "c"], 20))
>>> s["folds"], s["rmse"] < 1
(3, True)
"""

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular

from pipeline.gp.portable import PortableGP


def _k(A, B, outputscale, lengthscale):
    """The SE kernel of eq. (5) between the rows of ``A`` and ``B`` (:meth:`PortableGP.cross_kernel`'s)."""
    support = PortableGP("exact", Z=B, w=np.zeros(len(B)), mean_constant=0.0, outputscale=outputscale,
                         lengthscale=lengthscale, noise=0.0)
    return support.cross_kernel(A)


def condition(variant, hp, X, y, Xs, Z=None):
    """Predictive mean and variance (latent + noise) at ``Xs`` of ``variant`` conditioned on ``(X, y)``.

    Parameters
    ----------
    variant : {"exact", "sparse", "svgp"}
    hp : dict
        ``outputscale``, ``lengthscale`` (float or list), ``noise``, ``mean_constant``.
    X, y : ndarray
        The rows to condition on.
    Xs : ndarray
        Where to predict.
    Z : ndarray, optional
        Inducing points (``sparse``, ``svgp``).
    """
    sf2, noise, c = float(hp["outputscale"]), float(hp["noise"]), float(hp["mean_constant"])
    ls = np.broadcast_to(np.atleast_1d(np.asarray(hp["lengthscale"], dtype=float)), (X.shape[1],))
    r = y - c
    if variant == "exact":
        K = _k(X, X, sf2, ls) + noise * np.eye(len(X))
        L = cho_factor(K, lower=True)
        Ks = _k(Xs, X, sf2, ls)
        mean = c + Ks @ cho_solve(L, r)
        V = solve_triangular(L[0], Ks.T, lower=True)
        var = sf2 - np.sum(V * V, axis=0) + noise
        return mean, np.maximum(var, 1e-12)
    Kuu = _k(Z, Z, sf2, ls) + 1e-8 * sf2 * np.eye(len(Z))
    Kuf = _k(Z, X, sf2, ls)
    Ksu = _k(Xs, Z, sf2, ls)
    S = cho_factor(Kuu + Kuf @ Kuf.T / noise, lower=True)
    mean = c + Ksu @ cho_solve(S, Kuf @ r) / noise
    Luu = cho_factor(Kuu, lower=True)
    q = np.sum(Ksu * cho_solve(Luu, Ksu.T).T, axis=1)            # Q_ss = K_su K_uu^-1 K_us
    s = np.sum(Ksu * cho_solve(S, Ksu.T).T, axis=1)             # K_su Sigma K_us
    return mean, np.maximum(sf2 - q + s + noise, 1e-12)


def folds_of(groups, k=None, names=None):
    """Fold label per row: one fold per group, or ``k`` folds of whole groups (the sorted ``names``, default the
    groups present, dealt round-robin)."""
    names = sorted(set(groups)) if names is None else list(names)
    if k is None or k >= len(names):
        return np.asarray(groups)
    deal = {g: i % int(k) for i, g in enumerate(names)}
    return np.array([deal[g] for g in groups])


def grouped_scores(variant, hp, X, y, groups, Z=None, k=None, evaluate=None):
    """Leave-groups-out one-step scores of a fitted GP (module doc).

    Parameters
    ----------
    variant, hp, Z
        As :func:`condition`.
    X, y : ndarray
        The rows the variant was trained on (what a fold's prediction is conditioned on).
    groups : array-like
        The driver of each row.
    k : int, optional
        Folds of whole drivers (default: one per driver).
    evaluate : tuple, optional
        ``(X_eval, y_eval, groups_eval)``: the rows a fold is scored on (default ``X, y, groups``).  An exact
        GP trained on a subset is scored on all the held-out drivers' rows, not only the subset's: rows the
        training never saw, as on the test runs.

    Returns
    -------
    dict
        ``rmse`` and ``nlpd`` (means over folds), ``folds``, ``per_fold`` (``{fold: {rmse, nlpd, n}}``).
    """
    Xe, ye, ge = evaluate if evaluate is not None else (X, y, groups)
    names = sorted(set(np.asarray(groups).tolist()) | set(np.asarray(ge).tolist()))
    fold, fold_e = folds_of(np.asarray(groups), k, names), folds_of(np.asarray(ge), k, names)
    per = {}
    for f in sorted(set(fold_e.tolist()), key=str):
        held, test = fold == f, fold_e == f
        if held.all():
            continue
        mean, var = condition(variant, hp, X[~held], y[~held], Xe[test], Z)
        err = ye[test] - mean
        per[str(f)] = {"rmse": float(np.sqrt(np.mean(err ** 2))),
                       "nlpd": float(np.mean(0.5 * np.log(2 * np.pi * var) + 0.5 * err ** 2 / var)),
                       "n": int(test.sum())}
    return {"rmse": float(np.mean([v["rmse"] for v in per.values()])) if per else float("nan"),
            "nlpd": float(np.mean([v["nlpd"] for v in per.values()])) if per else float("nan"),
            "folds": len(per), "per_fold": per}


def choose(scores, degenerate=None):
    """The variant with the lowest grouped RMSE among those not ``degenerate`` (all of them when every one is).

    Parameters
    ----------
    scores : dict
        ``{variant: grouped_scores(...)}``.
    degenerate : dict, optional
        ``{variant: bool}``.

    Returns
    -------
    dict
        ``variant``, ``criterion``, ``ranking`` (variants, best first), ``excluded`` (degenerate or not
        scored, ``rmse`` None: an exact GP too large to solve per fold).
    """
    degenerate = degenerate or {}
    scored = [v for v in scores if scores[v]["rmse"] is not None and np.isfinite(scores[v]["rmse"])]
    usable = [v for v in scored if not degenerate.get(v)] or scored or list(scores)
    ranking = sorted(usable, key=lambda v: (scores[v]["rmse"] if v in scored else np.inf,
                                             scores[v]["nlpd"] if v in scored else np.inf))
    return {"variant": ranking[0], "criterion": "lowest leave-drivers-out one-step RMSE (pipeline/gp/grouped.py)",
            "ranking": ranking, "excluded": sorted(v for v in scores if v not in usable)}
