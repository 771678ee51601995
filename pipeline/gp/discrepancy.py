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
        simulated side by side.  With neither ``arx`` nor ``free_run`` no model is simulated: the rows, their
        inputs and ``train_sample`` are the same (they do not depend on the model), ``v_arx`` and ``d`` are NaN
        (what sizing a GP before it is trained needs, :func:`pipeline.study.gp_training.planned`).

    Returns
    -------
    DataFrame
        ``run_id``, ``split``, ``time``, ``vh_prev``, ``vl_prev``, ``v_arx``,
        ``v_follower``, ``d``, ``valid`` and ``train_sample`` (rows in the GP
        training set).  The first sample of each run has no ``a_{j-1}`` and is
        dropped.
    """
    table = table.sort_values("run_id", kind="stable")   # the runs in run_id order, each run's rows as they came
    ids = table.run_id.to_numpy()
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]]) if len(ids) else np.array([], dtype=int)
    bounds = list(zip(starts, np.r_[starts[1:], len(ids)].astype(int)))
    col = {c: table[c].to_numpy() for c in ("time", "v_leader", "v_follower", "valid", "split")}
    if free_run is None and arx is None:
        sims = [np.full(b - a, np.nan) for a, b in bounds]
    elif free_run is None:
        sims = arx.simulate_many([col["v_leader"][a:b] for a, b in bounds])
    else:
        sims = free_run([table.iloc[a:b] for a, b in bounds])
    out = {k: [] for k in ("time", "vh_prev", "vl_prev", "v_arx", "v_follower", "d", "valid", "train_sample")}
    for (a, b), v_arx in zip(bounds, sims):
        u, y, valid = col["v_leader"][a:b], col["v_follower"][a:b], col["valid"][a:b]
        v_arx = np.asarray(v_arx, dtype=float)
        ok = valid[1:] & valid[:-1]
        pick = np.zeros(b - a - 1, dtype=bool)
        if col["split"][a] == "train":
            pick[offset::subsample] = True
        for k, v in (("time", col["time"][a + 1:b]), ("vh_prev", y[:-1]), ("vl_prev", u[:-1]), ("v_arx", v_arx[1:]),
                     ("v_follower", y[1:]), ("d", y[1:] - v_arx[1:]), ("valid", ok), ("train_sample", pick & ok)):
            out[k].append(v)
    rows = [b - a - 1 for a, b in bounds]
    frame = pd.DataFrame({"run_id": np.repeat(ids[starts], rows), "split": np.repeat(col["split"][starts], rows)})
    for k, parts in out.items():
        frame[k] = np.concatenate(parts) if parts else np.array([], dtype=bool if k in ("valid", "train_sample")
                                                                 else float)
    return frame


def training_arrays(frame):
    """``(X, y)`` float64 arrays of the GP training set."""
    sel = frame[frame.train_sample]
    return sel[list(INPUTS)].to_numpy(dtype=float), sel[TARGET].to_numpy(dtype=float)
