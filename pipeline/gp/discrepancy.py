"""GP discrepancy data, eq. (9)-(10).

For every run the ARX model is simulated open loop from the run's leader
velocity; the target is ``d_j = v_H(j) - v_ARX(j)`` and the input is the
measured discrepancy state ``a_{j-1} = (v_H(j-1), v_leader(j-1))``.
"""

import numpy as np
import pandas as pd

INPUTS = ("vh_prev", "vl_prev")
TARGET = "d"


def discrepancy_frame(table, arx, subsample, offset=0, free_run=None):
    """Eq. (10) rows for every run of a tidy table.

    Parameters
    ----------
    table : DataFrame
        The ingested runs (``run_id``, ``split``, ``time``, ``v_leader``,
        ``v_follower``, ``valid``).
    arx : ARX
    subsample : int
        Keep every ``subsample``-th row of each train run for the GP training
        set (the paper: 5, i.e. 20%); test runs are kept whole.
    offset : int
        Index of the first kept row within each train run.
    free_run : callable, optional
        ``free_run(groups) -> velocities``: the model's free run of each run (a list of the runs' rows, in
        ``run_id`` order), for a model that needs more than the leader velocity (the spacing model of
        :mod:`pipeline.hv.spacing`, which also needs the positions); default
        ``arx.simulate_many`` of the leader velocities.  Called once with every run, so that the runs can be
        simulated side by side.

    Returns
    -------
    DataFrame
        ``run_id``, ``split``, ``time``, ``vh_prev``, ``vl_prev``, ``v_arx``,
        ``v_follower``, ``d``, ``valid`` and ``train_sample`` (rows in the GP
        training set).  The first sample of each run has no ``a_{j-1}`` and is
        dropped.
    """
    parts = []
    groups = list(table.groupby("run_id", sort=True))
    if free_run is None:
        sims = arx.simulate_many([g.v_leader.to_numpy() for _, g in groups])
    else:
        sims = free_run([g for _, g in groups])
    for (run_id, g), v_arx in zip(groups, sims):
        u, y = g.v_leader.to_numpy(), g.v_follower.to_numpy()
        valid = g.valid.to_numpy()
        v_arx = np.asarray(v_arx, dtype=float)
        n = len(y)
        f = pd.DataFrame({
            "run_id": run_id, "split": g.split.iloc[0], "time": g.time.to_numpy()[1:],
            "vh_prev": y[:-1], "vl_prev": u[:-1], "v_arx": v_arx[1:], "v_follower": y[1:],
            "d": y[1:] - v_arx[1:], "valid": valid[1:] & valid[:-1],
        })
        pick = np.zeros(n - 1, dtype=bool)
        if g.split.iloc[0] == "train":
            pick[offset::subsample] = True
        f["train_sample"] = pick & f.valid.to_numpy()
        parts.append(f)
    return pd.concat(parts, ignore_index=True)


def training_arrays(frame):
    """``(X, y)`` float64 arrays of the GP training set."""
    sel = frame[frame.train_sample]
    return sel[list(INPUTS)].to_numpy(dtype=float), sel[TARGET].to_numpy(dtype=float)
