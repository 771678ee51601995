"""Output-error identification of eq. (1) from leader/follower velocity traces.

For a parameter vector the model is discretised exactly as the later stages use
it (Pade delay, ZOH at ``dt``, :meth:`HumanTF.discretise`), simulated open loop
with :meth:`ARX.simulate` (side by side for many traces, :meth:`ARX.simulate_many`), and the residuals against the measured follower
velocity are minimised by bounded least squares from several starts.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from pipeline.hv.tf import HumanTF
from pipeline.common.scoring import rms


@dataclass
class FitResult:
    """Outcome of :func:`fit_tf`.

    Attributes
    ----------
    tf : HumanTF
        Best parameters.
    rmse : float
        Output-error RMSE over all traces, m/s.
    rmse_per_trace : list of float
    starts : list of dict
        Each start's initial point, final point, RMSE and optimiser status.
    """

    tf: HumanTF
    rmse: float
    rmse_per_trace: list
    starts: list


def output_error(tf, traces, dt, pade_order=2):
    """Residuals ``ARX(tf) - measured`` for each ``(v_leader, v_follower[, valid])`` trace.

    A trace's optional third item is a boolean mask: only those samples are scored
    (the simulation still runs through the others).
    """
    arx = tf.discretise(dt, pade_order)
    sims = arx.simulate_many([t[0] for t in traces])   # side by side for many traces: the same floats
    out = []
    for (u, y, *ok), sim in zip(traces, sims):
        r = sim - y
        out.append(r[ok[0]] if ok else r)
    return out


def fit_tf(traces, dt, bounds, initial, n_starts=8, seed=0, pade_order=2, max_nfev=400):
    """Fit K, Tz, gamma, Tw, Td of eq. (1) by output-error least squares.

    Parameters
    ----------
    traces : list of tuple
        ``(v_leader, v_follower)`` pairs, or ``(v_leader, v_follower, valid)``
        triples with a boolean mask of the samples to score, on a uniform grid
        of step ``dt``; each starts at rest (zero histories).
    dt : float
        Sample time, s.
    bounds : dict
        ``{name: (low, high)}`` for each of :attr:`HumanTF.NAMES`.
    initial : dict
        First start; the other ``n_starts - 1`` are drawn uniformly inside the
        bounds from ``numpy.random.default_rng(seed)``.
    n_starts : int
    seed : int
    pade_order : int
    max_nfev : int
        Function-evaluation cap for each start.

    Returns
    -------
    FitResult
    """
    names = HumanTF.NAMES
    lo = np.array([bounds[n][0] for n in names], dtype=float)
    hi = np.array([bounds[n][1] for n in names], dtype=float)
    if np.any(lo >= hi):
        raise ValueError("identification bounds need low < high for every parameter")
    rng = np.random.default_rng(seed)
    x0s = [np.clip([initial[n] for n in names], lo, hi)]
    x0s += [lo + rng.random(len(names)) * (hi - lo) for _ in range(max(0, n_starts - 1))]
    n_total = sum(int(np.sum(t[2])) if len(t) > 2 else len(t[1]) for t in traces)

    def residual(x):
        try:
            r = np.concatenate(output_error(HumanTF.from_array(x), traces, dt, pade_order))
        except (ValueError, np.linalg.LinAlgError):
            return np.full(n_total, 1e3)
        return np.where(np.isfinite(r), r, 1e3)

    starts, best = [], None
    for x0 in x0s:
        sol = least_squares(residual, x0, bounds=(lo, hi), x_scale=hi - lo, max_nfev=max_nfev, method="trf")
        rmse = rms(sol.fun)
        starts.append({"x0": dict(zip(names, map(float, x0))), "x": dict(zip(names, map(float, sol.x))),
                       "rmse": rmse, "status": int(sol.status), "nfev": int(sol.nfev)})
        if best is None or rmse < best[1]:
            best = (sol.x, rmse)
    tf = HumanTF.from_array(best[0])
    per = [rms(r) for r in output_error(tf, traces, dt, pade_order)]
    return FitResult(tf=tf, rmse=best[1], rmse_per_trace=per, starts=starts)


def at_bounds(tf, bounds, rtol=1e-3, names=HumanTF.NAMES):
    """Parameters of a fit that ended on a bound of the search box.

    A fit stopped by a bound is the bound's value, not an estimate: widen the bound
    (``identify.bounds``) and fit again, or read the parameter as "at least"/"at most".

    Parameters
    ----------
    tf : HumanTF or dict
        The fitted parameters.
    bounds : dict
        ``{name: (low, high)}`` as passed to :func:`fit_tf`.
    rtol : float
        Distance to a bound, as a fraction of the bound's width, that counts as on it.
    names : sequence of str
        The parameters to check (default eq. 1's; the spacing model passes its fitted ones).

    Returns
    -------
    dict
        ``{name: "lower" | "upper"}`` for the parameters on a bound (empty when none).

    Examples
    --------
    >>> b = {"K": (0.5, 1.5), "Tz": (0, 15), "gamma": (0.2, 2), "Tw": (0.3, 10), "Td": (0.05, 2)}
    >>> at_bounds({"K": 1.0, "Tz": 6.9, "gamma": 1.72, "Tw": 4.8, "Td": 2.0}, b)
    {'Td': 'upper'}
    """
    values = tf.to_dict() if hasattr(tf, "to_dict") else tf
    out = {}
    for name in names:
        lo, hi = (float(v) for v in bounds[name])
        tol = rtol * (hi - lo)
        if values[name] - lo <= tol:
            out[name] = "lower"
        elif hi - values[name] <= tol:
            out[name] = "upper"
    return out

