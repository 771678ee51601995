"""Output-error identification of the spacing model (:mod:`pipeline.hv.spacing`) from logged runs.

The machinery of :mod:`pipeline.hv.identify` (bounded least squares from
several starts, the model discretised exactly as the later stages use it), with
two differences: a run is simulated in free run from the vehicle ahead's
velocity *and position*, the HV integrating its own position, and the residual
scores the simulated gap beside the simulated velocity, the gap's residual
weighted by ``gap_weight`` (m/s per m).  The runs are simulated as one batch,
and the finite differences of the Jacobian as one more (one column per
perturbed parameter set), so a fit costs a few seconds.
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from pipeline.common.scoring import rms, rmse
from pipeline.hv.spacing import HumanModel, free_run, side_by_side

NAMES = HumanModel.NAMES
DIVERGED = 1e3   # residual cap: a candidate whose free run diverges scores this, and the search moves on


@dataclass(frozen=True)
class GapTrace:
    """One logged run: the vehicle ahead's velocity and position, the HV's, and the scored samples."""

    v_leader: np.ndarray
    p_leader: np.ndarray
    v_follower: np.ndarray
    p_follower: np.ndarray
    valid: np.ndarray = None

    @classmethod
    def from_frame(cls, g):
        """From a run's rows of ``runs.parquet`` (columns v_leader, p_leader, v_follower, p_follower, valid)."""
        return cls(*(g[c].to_numpy(dtype=float) for c in ("v_leader", "p_leader", "v_follower", "p_follower")),
                   g["valid"].to_numpy(dtype=bool) if "valid" in g else None)


class Batch:
    """Runs padded to one length, simulated together (padding is never scored)."""

    def __init__(self, traces):
        self.vl, self.pl, self.vf, self.pf = (side_by_side([getattr(t, c) for t in traces])
                                              for c in ("v_leader", "p_leader", "v_follower", "p_follower"))
        self.mask = np.zeros(self.vl.shape, dtype=bool)
        for j, t in enumerate(traces):
            self.mask[:len(t.v_leader), j] = True if t.valid is None else t.valid
        self.p0 = self.pf[0]
        self.lengths = [len(t.v_leader) for t in traces]

    def simulate(self, models, dt, pade_order=2):
        """Free runs of ``models`` (list of :class:`HumanModel`): ``v, p`` of shape (n, runs, models).

        A model that cannot be discretised gets NaN.
        """
        coef = np.full((3, 4, len(models)), np.nan)
        g0, h = np.zeros(len(models)), np.zeros(len(models))
        for i, m in enumerate(models):
            try:
                d = m.discretise(dt, pade_order)
            except (ValueError, np.linalg.LinAlgError):
                continue
            coef[:, :, i] = d.arx.c, d.arx.b, d.s
            g0[i], h[i] = d.g0, d.h
        return free_run(*coef, g0, h, self.vl[:, :, None], self.pl[:, :, None], self.p0[:, None], dt)

    def residuals(self, models, dt, gap_weight, pade_order=2):
        """Scored residuals, shape (samples, models): velocity then ``gap_weight`` x gap."""
        with np.errstate(all="ignore"):   # a diverging candidate is capped below, not an error
            v, p = self.simulate(models, dt, pade_order)
            rv = (v - self.vf[:, :, None])[self.mask]
            rg = gap_weight * (self.pf[:, :, None] - p)[self.mask]   # gap error = simulated - measured gap
        r = np.concatenate([rv, rg]) if gap_weight else rv
        return np.clip(np.nan_to_num(r, nan=DIVERGED), -DIVERGED, DIVERGED)


def scores(model, traces, dt, pade_order=2):
    """Per run: free-run velocity RMSE (m/s) and gap RMSE (m) of one model, on the scored samples."""
    batch = Batch(traces)
    v, p = batch.simulate([model], dt, pade_order)
    out = []
    for j, k in enumerate(batch.lengths):
        ok = batch.mask[:k, j]
        out.append({"velocity_rmse": rmse(v[:k, j, 0], batch.vf[:k, j], ok),
                    "gap_rmse": rmse(batch.pf[:k, j], p[:k, j, 0], ok)})
    return out


def free_runs(model, traces, dt, pade_order=2):
    """Each run's simulated HV velocity and gap (lists of arrays), for figures."""
    batch = Batch(traces)
    v, p = batch.simulate([model], dt, pade_order)
    return [(v[:k, j, 0], batch.pl[:k, j] - p[:k, j, 0]) for j, k in enumerate(batch.lengths)]


@dataclass
class SpacingFit:
    """Outcome of :func:`fit_spacing`: the best model, its objective RMSE and every start."""

    model: HumanModel
    rmse: float
    starts: list


def fit_spacing(traces, dt, bounds, initial, gap_weight, form="lag", n_starts=4, seed=0, pade_order=2,
                max_nfev=200, fixed=None, tol=1e-8, only=None):
    """Fit eq. (1) and the spacing response jointly by output-error least squares.

    Parameters
    ----------
    traces : list of GapTrace
        Runs starting at rest, on a uniform grid of step ``dt``.
    dt : float
    bounds : dict
        ``{name: (low, high)}`` for each of :data:`NAMES`.
    initial : dict
        First start; the others are uniform in the bounds from ``default_rng(seed)``.
    gap_weight : float
        Weight of the gap residual, m/s per m (0: velocity only).
    form : {"lag", "command"}
        :class:`pipeline.hv.spacing.HumanModel`'s form.
    n_starts, seed, pade_order, max_nfev : int
    fixed : dict, optional
        Parameters held at a value (e.g. ``{"k_g": 0.0}`` for eq. (1) alone); not fitted.
    tol : float
        ``ftol`` and ``xtol`` of :func:`scipy.optimize.least_squares` (its default 1e-8; a
        bootstrap refit from a nearby start needs less).
    only : int, optional
        Run only this start of the ``n_starts`` (the same point as in a full fit), so that
        the starts can be tasks of their own; the caller keeps the best.

    Returns
    -------
    SpacingFit
    """
    fixed = dict(fixed or {})
    free = [n for n in NAMES if n not in fixed]
    lo = np.array([bounds[n][0] for n in free], dtype=float)
    hi = np.array([bounds[n][1] for n in free], dtype=float)
    if np.any(lo >= hi):
        raise ValueError("identification bounds need low < high for every parameter")
    batch = Batch(traces)

    def model(x):
        d = dict(fixed, **dict(zip(free, x)))
        return HumanModel.from_array([d[n] for n in NAMES], form)

    # One batch simulation gives the residuals and the forward differences together (a batch of
    # eight models costs about what one does); jac(x) then reuses the differences of fun(x).
    cache = {}

    def evaluate(x):
        key = x.tobytes()
        if key not in cache:
            step = np.sqrt(np.finfo(float).eps) * np.maximum(1.0, np.abs(x))
            step = np.where(x + step > hi, -step, step)
            xs = [x] + [x + np.eye(len(x))[j] * step[j] for j in range(len(x))]
            r = batch.residuals([model(z) for z in xs], dt, gap_weight, pade_order)
            cache.clear()
            cache[key] = (r[:, 0], (r[:, 1:] - r[:, :1]) / step)
        return cache[key]

    def fun(x):
        return evaluate(x)[0]

    def jac(x):
        return evaluate(x)[1]

    rng = np.random.default_rng(seed)
    x0s = [np.clip([initial[n] for n in free], lo, hi)]
    x0s += [lo + rng.random(len(free)) * (hi - lo) for _ in range(max(0, n_starts - 1))]
    starts, best = [], None
    for x0 in x0s if only is None else [x0s[only]]:
        sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), x_scale=hi - lo, max_nfev=max_nfev, method="trf",
                            ftol=tol, xtol=tol)
        r = rms(sol.fun)
        starts.append({"x0": dict(zip(free, map(float, x0))), "x": dict(zip(free, map(float, sol.x))),
                       "rmse": r, "status": int(sol.status), "nfev": int(sol.nfev)})
        if best is None or r < best[1]:
            best = (sol.x, r)
    return SpacingFit(model=model(best[0]), rmse=best[1], starts=starts)


def interval(samples, level=0.95):
    """Percentile interval ``{name: [low, high]}`` of bootstrap samples.

    References
    ----------
    B. Efron, R. J. Tibshirani, *An Introduction to the Bootstrap*, Chapman & Hall, 1993, ch. 13.
    """
    a = (1.0 - level) / 2.0
    return {n: [float(np.quantile([s[n] for s in samples], a)), float(np.quantile([s[n] for s in samples], 1 - a))]
            for n in NAMES}
