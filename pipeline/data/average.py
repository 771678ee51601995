"""Per-scenario and pooled average traces on the common grid (paper Sec. 2.4).

The paper identifies eq. (1) from "mean values for each recorded data point".
Because eq. (1) is linear and every run starts at rest, the mean follower
trace is the model's response to the mean leader trace, so averaging runs that
share a lead profile (and even pooling runs of different profiles) keeps the
input-output relation while averaging out driver-to-driver noise.
"""

import numpy as np
import pandas as pd


def average_runs(table, runs):
    """Sample-wise mean of ``v_leader`` and ``v_follower`` over ``runs``.

    Samples with ``valid == False`` are left out of the mean; a time point with
    no valid sample is interpolated from its neighbours.  The common grid ends
    with the shortest run.

    Returns
    -------
    DataFrame
        Columns ``time``, ``v_leader``, ``v_follower``, ``n_runs``.
    """
    parts = [table[table.run_id == r] for r in runs]
    n = min(len(p) for p in parts)
    stack = {c: np.stack([p[c].to_numpy()[:n] for p in parts]) for c in ("v_leader", "v_follower")}
    valid = np.stack([p["valid"].to_numpy()[:n] for p in parts])
    count = valid.sum(axis=0)
    out = {"time": parts[0]["time"].to_numpy()[:n]}
    for c, x in stack.items():
        with np.errstate(invalid="ignore", divide="ignore"):
            m = np.where(valid, x, 0.0).sum(axis=0) / count
        if (count == 0).any():
            ok = count > 0
            m[~ok] = np.interp(out["time"][~ok], out["time"][ok], m[ok])
        out[c] = m
    out["n_runs"] = count.astype(int)
    return pd.DataFrame(out)


def average_table(table):
    """Averages for the subsets ``train`` and ``all``: one per scenario and one pooled.

    Returns
    -------
    DataFrame
        Columns ``subset``, ``group``, ``scenario``, ``runs`` (comma-separated run
        ids) plus those of :func:`average_runs`.
    """
    frames = []
    for subset, sub in (("train", table[table.split == "train"]), ("all", table)):
        if sub.empty:
            continue
        groups = [(f"scenario_{s}", s, sorted(sub[sub.scenario == s].run_id.unique())) for s in sorted(sub.scenario.unique())]
        groups.append(("pooled", "all", sorted(sub.run_id.unique())))
        for group, scenario, runs in groups:
            avg = average_runs(sub, runs)
            avg.insert(0, "subset", subset)
            avg.insert(1, "group", group)
            avg.insert(2, "scenario", str(scenario))
            avg.insert(3, "runs", ",".join(runs))
            frames.append(avg)
    return pd.concat(frames, ignore_index=True)
