"""Per-driver fits of the spacing response (``k_g, g0, h``) with the pooled dynamics held, each with its interval.
"""

import numpy as np

from pipeline.common.pool import map_unordered
from pipeline.common.scoring import rms
from pipeline.hv.identify import at_bounds
from pipeline.hv.pairs import (
    interval_ar1,
)
from pipeline.study.car_following.calibration import simulate
from pipeline.study.car_following.settings import HUMAN_NAMES


def driver_task(item):
    """One driver's ``k_g``, ``g0`` and ``h`` by least squares on its run's gap, the pooled dynamics held."""
    from scipy.optimize import least_squares

    name, batch, start, bounds, s = item
    free = ("k_g", "g0", "h")
    lo = np.array([bounds[n][0] for n in free])
    hi = np.array([bounds[n][1] for n in free])

    def vec(z):
        return np.array([start[n] if n not in free else z[free.index(n)] for n in HUMAN_NAMES[:-1]] + [0.0])

    def residual(z):
        with np.errstate(all="ignore"):
            gap, _ = simulate("human", vec(z), batch, s.dt, s.pade_order)
        r = gap[:batch.lengths[0], 0] - batch.gap[:batch.lengths[0], 0]
        return np.clip(np.nan_to_num(r, nan=1e3), -1e3, 1e3)

    z0 = np.clip([start[n] for n in free], lo, hi)
    res = least_squares(residual, z0, bounds=(lo, hi), x_scale="jac", max_nfev=100)
    parameters = dict(zip(free, (float(v) for v in res.x)))
    low, high, rho, n_eff = interval_ar1(res.jac, res.fun, res.x, lo, hi, s.driver_level)
    return {"pair": name, "parameters": parameters, "spacing_rmse": rms(res.fun), "evaluations": int(res.nfev),
            "at_bound": at_bounds(parameters, bounds, 1e-6, free),
            "interval": {n: [float(a), float(b)] for n, a, b in zip(free, low, high)},
            "residual_rho": rho, "effective_samples": n_eff}


def driver_fits(pooled, train, s, progress=None):
    """Each train driver's own spacing response (:func:`driver_task`), from the pooled fit, on a process pool."""
    start = dict(pooled["parameters"])
    start["g0"] = start["g0"] * (1.0 - start.get("anchor", 0.0))   # the standstill gap the anchor did not take
    items = [(train.names[j], train.single(j), start, s.human_bounds, s) for j in range(len(train.lengths))]
    it = map_unordered(driver_task, items, s.workers, s.backend)
    out = [None] * len(items)
    for n, r in (progress(it, total=len(items)) if progress else it):
        out[n] = r
    return out
