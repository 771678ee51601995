"""The drivers as a population: each driver's fitted parameters side by side, and their distribution.

A driver is described by its own fits: eq. (1)'s ``K, Tz, gamma, Tw, Td`` (``identify``'s per-driver fit),
the spacing response ``k_g, g0, h`` of its spacing model (``identify_spacing``, when the data has
positions) and the lag-1 autocorrelation ``rho`` of its deviation from the controller's model
(``plant_models``' AR(1) fit of the controller GP's standardised one-step residuals on its runs).
:func:`driver_table` gathers them, :func:`describe` summarises each column over the drivers.

Examples
--------
>>> t = driver_table({"A": {"tf": {"K": 1.0, "Tz": 2.0, "gamma": 0.5, "Tw": 3.0, "Td": 0.2}},
...                   "B": {"tf": {"K": 0.9, "Tz": 4.0, "gamma": 0.7, "Tw": 2.0, "Td": 0.4}}})
>>> describe(t)["Tz"]["mean"], describe(t)["Tz"]["n"]
(3.0, 2)
"""

import numpy as np
import pandas as pd

TF = ("K", "Tz", "gamma", "Tw", "Td")
SPACING = ("k_g", "g0", "h")
RESIDUAL = ("rho",)
#: what each column is, for tables and figures
UNITS = {"K": "-", "Tz": "s", "gamma": "-", "Tw": "s", "Td": "s", "k_g": "1/s", "g0": "m", "h": "s", "rho": "-"}


def driver_table(tf_drivers, spacing_drivers=None, residual_drivers=None):
    """One row per driver, one column per parameter (missing fits are NaN).

    Parameters
    ----------
    tf_drivers : dict
        ``{driver: {"tf": {K, Tz, gamma, Tw, Td}}}`` (``models/transfer_function.json``'s ``drivers``).
    spacing_drivers : dict, optional
        ``{driver: {"model": {..., k_g, g0, h}}}`` (``models/spacing.json``'s ``drivers``).
    residual_drivers : dict, optional
        ``{driver: {"rho": ...}}`` (``models/plants/residuals.json``'s ``drivers``).

    Returns
    -------
    DataFrame indexed by driver
    """
    rows = {}
    for d, fit in tf_drivers.items():
        rows[d] = {k: float(fit["tf"][k]) for k in TF}
    for d, fit in (spacing_drivers or {}).items():
        rows.setdefault(d, {}).update({k: float(fit["model"][k]) for k in SPACING})
    for d, fit in (residual_drivers or {}).items():
        rows.setdefault(d, {})["rho"] = float(fit["rho"])
    cols = [c for c in (*TF, *SPACING, *RESIDUAL) if any(c in r for r in rows.values())]
    return pd.DataFrame.from_dict(rows, orient="index", columns=cols).sort_index()


def describe(table):
    """``{parameter: {n, mean, sd, min, q25, median, q75, max}}`` over the drivers of :func:`driver_table`
    (``sd`` with ``n - 1``; NaN with one driver)."""
    out = {}
    for c in table.columns:
        x = table[c].dropna().to_numpy(dtype=float)
        if not len(x):
            continue
        q = np.quantile(x, [0.0, 0.25, 0.5, 0.75, 1.0])
        out[c] = {"n": int(len(x)), "mean": float(x.mean()), "sd": float(x.std(ddof=1)) if len(x) > 1 else float("nan"),
                  "min": float(q[0]), "q25": float(q[1]), "median": float(q[2]), "q75": float(q[3]), "max": float(q[4])}
    return out
