"""Car-following pairs side by side, their free-run scores, and a pooled calibration by a global optimiser.

The protocol of car-following calibration on real pairs (e.g. Punzo, Zheng and Montanino, *About calibration of
car-following dynamics of automated and human-driven vehicles: Methodology, guidelines and codes*, Transp. Res. C
128, 2021): one parameter vector per model, calibrated *pooled* over the train pairs; each held-out pair then
simulated open loop behind its recorded leader from its recorded initial state, and scored by the RMSE of its
net gap (spacing) and of its speed, and by whether its gap stays above zero.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import differential_evolution

from pipeline.common.scoring import rmse
from pipeline.hv.arx import free_run_columns
from pipeline.hv.spacing import side_by_side

OBJECTIVES = ("spacing", "speed")
#: pooled: the RMSE over every sample of every pair; mean: the mean over the pairs of each pair's RMSE
AGGREGATES = ("pooled", "mean")
FAILED = 1e6   # the objective of a candidate whose free run is not finite


@dataclass(frozen=True)
class PairBatch:
    """Pairs padded to one length, one per column (the padding is never scored).

    ``v_leader`` and ``p_leader`` are the leader's speed and rear position, ``x0`` and ``v0`` the follower's
    recorded position and speed at the first sample, ``gap`` and ``speed`` the recorded net gap and follower
    speed, ``lengths`` the samples of each pair, ``names`` their run ids.
    """

    v_leader: np.ndarray
    p_leader: np.ndarray
    gap: np.ndarray
    speed: np.ndarray
    x0: np.ndarray
    v0: np.ndarray
    lengths: np.ndarray
    names: tuple

    @classmethod
    def from_runs(cls, runs):
        """From ``(name, frame)`` pairs whose frames have v_leader, p_leader, v_follower and p_follower."""
        names = tuple(n for n, _ in runs)
        cols = {c: [g[c].to_numpy(dtype=float) for _, g in runs] for c in ("v_leader", "p_leader", "v_follower",
                                                                         "p_follower")}
        gap = [pl - pf for pl, pf in zip(cols["p_leader"], cols["p_follower"])]
        return cls(v_leader=side_by_side(cols["v_leader"]), p_leader=side_by_side(cols["p_leader"]),
                   gap=side_by_side(gap), speed=side_by_side(cols["v_follower"]),
                   x0=np.array([x[0] for x in cols["p_follower"]]), v0=np.array([v[0] for v in cols["v_follower"]]),
                   lengths=np.array([len(x) for x in cols["v_leader"]], dtype=np.int64), names=names)

    def single(self, j):
        """Pair ``j`` alone, as a batch of one."""
        n = int(self.lengths[j])
        return PairBatch(v_leader=self.v_leader[:n, j:j + 1], p_leader=self.p_leader[:n, j:j + 1],
                         gap=self.gap[:n, j:j + 1], speed=self.speed[:n, j:j + 1], x0=self.x0[j:j + 1],
                         v0=self.v0[j:j + 1], lengths=self.lengths[j:j + 1], names=(self.names[j],))

    def mask(self):
        m = np.zeros(self.gap.shape, dtype=bool)
        for j, n in enumerate(self.lengths):
            m[:n, j] = True
        return m


def anchored_g0(g0, h, anchor, s_init, v_init):
    """The standstill gap ``(1 - anchor) g0 + anchor max(s_init - h v_init, 0)`` (m; element-wise, e.g. one per
    pair of a batch, ``s_init = batch.gap[0]``, ``v_init = batch.v0``).

    With ``anchor = 0`` every pair has the pooled ``g0``.  With ``anchor > 0`` a share of it comes from the gap the
    driver keeps when first seen, ``s_init`` at speed ``v_init``, taken back to standstill along the time headway
    ``h``: drivers differ in the gaps they keep (Ossen and Hoogendoorn, *Heterogeneity in car-following behavior:
    Theory and empirics*, Transp. Res. C 19, 2011), and a pooled model that reads the recorded initial state, as
    the protocol hands it to every model, can take part of that difference from it.
    """
    return (1.0 - anchor) * g0 + anchor * np.maximum(s_init - h * v_init, 0.0)


def holding_gain(arx):
    """The steady-state gain ``sum(b) / (1 + sum(c))`` of eq. (3): the input ``v_init / gain`` holds ``v_init``."""
    return float(np.sum(arx.b) / (1.0 + np.sum(arx.c)))


def human_free_run(model, batch, dt, anchor=0.0, pade_order=2, floor=0.0):
    """Free runs of the toolkit's human (:class:`pipeline.hv.spacing.HumanModel`) behind recorded leaders.

    The one ARX recursion (:func:`pipeline.hv.arx.free_run_columns`) from each pair's recorded state: the HV's
    velocity history at its first recorded speed, the input history at the speed that holds it (``v_init / K``),
    zero spacing errors, its position at the recorded one; velocities bounded below by ``floor`` (a car that
    stops does not reverse).  ``k_g = 0`` is eq. (1) velocity only.

    Returns
    -------
    gap, speed : ndarray, shape (n, m)
        Net gap (m) and HV velocity (m/s); NaN after a pair's end.
    """
    d = model.discretise(dt, pade_order)
    gain = holding_gain(d.arx)
    g0 = anchored_g0(d.g0, d.h, anchor, batch.gap[0], batch.v0)
    v, p = free_run_columns(d.arx.c, d.arx.b, batch.v_leader, s=d.s, g0=g0, h=d.h, p_leader=batch.p_leader,
                            p_h0=batch.x0, dt=dt, v_h0=batch.v0, v_l0=batch.v0 / gain, floor=floor)
    gap = batch.p_leader - p
    speed = v.copy()
    pad = ~batch.mask()
    gap[pad] = np.nan
    speed[pad] = np.nan
    return gap, speed


def pair_rmse(sim, rec, lengths):
    """Each pair's RMSE of ``sim`` against ``rec`` over its own samples (shape (m,))."""
    return np.array([rmse(sim[:n, j], rec[:n, j]) for j, n in enumerate(lengths)])


def scores(gap, speed, batch):
    """Per pair: ``spacing_rmse`` (m), ``speed_rmse`` (m/s), ``min_gap`` (m) and ``collision_free`` (gap > 0)."""
    sp = pair_rmse(gap, batch.gap, batch.lengths)
    vs = pair_rmse(speed, batch.speed, batch.lengths)
    out = []
    for j, n in enumerate(batch.lengths):
        lo = float(np.min(gap[:n, j]))
        out.append({"pair": batch.names[j], "spacing_rmse": float(sp[j]), "speed_rmse": float(vs[j]),
                    "min_gap": lo, "collision_free": bool(lo > 0.0)})
    return out


def summary(rows):
    """Mean and median of the per-pair scores, and the share of collision-free pairs."""
    sp = np.array([r["spacing_rmse"] for r in rows])
    vs = np.array([r["speed_rmse"] for r in rows])
    return {"pairs": len(rows), "spacing_rmse_mean": float(np.mean(sp)), "spacing_rmse_median": float(np.median(sp)),
            "speed_rmse_mean": float(np.mean(vs)), "speed_rmse_median": float(np.median(vs)),
            "collision_free": float(np.mean([r["collision_free"] for r in rows]))}


def objective_value(gap, speed, batch, objective, aggregate):
    """The calibration objective of one free run (:data:`OBJECTIVES` x :data:`AGGREGATES`)."""
    sim, rec = (gap, batch.gap) if objective == "spacing" else (speed, batch.speed)
    r = pair_rmse(sim, rec, batch.lengths)
    if aggregate == "mean":
        value = float(np.mean(r))
    else:
        value = float(np.sqrt(np.sum(r * r * batch.lengths) / np.sum(batch.lengths)))
    return value if np.isfinite(value) else FAILED


def calibrate(simulate, bounds, batch, objective="spacing", aggregate="pooled", seed=0, maxiter=60, popsize=15,
              tol=1e-8):
    """Pooled calibration by differential evolution (Storn and Price, J. Global Optim. 11, 1997; scipy's).

    Parameters
    ----------
    simulate : callable
        ``simulate(x, batch) -> (gap, speed)``, the free runs of the parameter vector ``x``.
    bounds : sequence of (low, high)
        One per entry of ``x``; an entry with ``low == high`` is held there.
    batch : PairBatch
        The train pairs.
    objective, aggregate : str
        See :func:`objective_value`.
    seed, maxiter, popsize, tol
        scipy's ``differential_evolution`` (one process, so the result depends on the seed alone), polished by
        L-BFGS-B at the end.

    Returns
    -------
    x : ndarray
    value : float
        The objective at ``x``.
    evaluations : int
    """
    if objective not in OBJECTIVES or aggregate not in AGGREGATES:
        raise ValueError(f"objective {objective!r}, aggregate {aggregate!r}: use {OBJECTIVES} and {AGGREGATES}")
    lo = np.array([b[0] for b in bounds], dtype=float)
    hi = np.array([b[1] for b in bounds], dtype=float)
    free = hi > lo

    def full(z):
        x = lo.copy()
        x[free] = z
        return x

    def f(z):
        with np.errstate(all="ignore"):
            try:
                gap, speed = simulate(full(z), batch)
            except (ValueError, np.linalg.LinAlgError, ZeroDivisionError):
                return FAILED
            return objective_value(gap, speed, batch, objective, aggregate)

    res = differential_evolution(f, list(zip(lo[free], hi[free])), seed=seed, maxiter=maxiter, popsize=popsize,
                                 tol=tol, polish=True, workers=1, updating="immediate")
    return full(res.x), float(res.fun), int(res.nfev)


def interval_ar1(jac, residuals, x, lo, hi, level=0.95):
    """Wald intervals of a least-squares fit whose residuals are AR(1)-correlated, clipped to the bounds.

    The covariance ``s^2 (J^T J)^{-1}`` of independent residuals, with ``s^2 = sum r^2 / (n - p)``, inflated by
    ``(1 + rho) / (1 - rho)``: the variance of a mean of an AR(1) series of lag-1 autocorrelation ``rho`` over that
    of independent samples, i.e. ``n`` samples count as ``n_eff = n (1 - rho) / (1 + rho)`` (Wilks, *Statistical
    Methods in the Atmospheric Sciences*, 3rd ed., 2011, sec. 5.2.4).  A free run's gap error is smooth, so
    ``rho`` is near one and one run pins a parameter far less than its sample count says.  With
    ``n_eff <= p`` nothing is pinned: the interval is the bounds.

    Parameters
    ----------
    jac : ndarray, shape (n, p)
        The residuals' Jacobian at ``x`` (``scipy.optimize.least_squares``' ``jac``).
    residuals : ndarray, shape (n,)
    x, lo, hi : ndarray, shape (p,)
        The estimate and the bounds of the search.
    level : float

    Returns
    -------
    low, high : ndarray, shape (p,)
    rho, n_eff : float

    Examples
    --------
    >>> r = np.array([1.0, -1.0] * 50)   # alternating: rho < 0, nothing inflated; 1.96 sqrt(1 / 99)
    >>> low, high, rho, n_eff = interval_ar1(np.ones((100, 1)), r, np.array([0.0]), np.array([-5.0]), np.array([5.0]))
    >>> round(float(high[0]), 3), n_eff
    (0.197, 100.0)
    """
    from scipy.stats import norm

    r = np.asarray(residuals, dtype=float)
    n, p = np.shape(jac)
    d = r - r.mean()
    rho = float(np.dot(d[1:], d[:-1]) / np.dot(d, d)) if np.dot(d, d) > 0 else 0.0
    rho_pos = min(max(rho, 0.0), 0.999999)
    n_eff = n * (1.0 - rho_pos) / (1.0 + rho_pos)
    lo, hi, x = (np.asarray(v, dtype=float) for v in (lo, hi, x))
    if n_eff <= p or n <= p:
        return lo.copy(), hi.copy(), rho, float(n_eff)
    s2 = float(np.dot(r, r)) / (n - p)
    cov = np.linalg.pinv(jac.T @ jac) * s2 * (n / n_eff)
    half = norm.ppf(0.5 + 0.5 * level) * np.sqrt(np.maximum(np.diag(cov), 0.0))
    return np.maximum(x - half, lo), np.minimum(x + half, hi), rho, float(n_eff)
