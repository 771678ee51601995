"""The groups of runs a model is fitted to: per driver, per dataset, leave-one-driver-out.

Shared by the identification stages (eq. 1, :mod:`pipeline.stages.identify`, and
the spacing model, :mod:`pipeline.stages.identify_spacing`), so that a driver's
leave-out model means the same runs in both.
"""

from pathlib import Path


def driver_folds(drivers, kfold_above=None, folds=10):
    """``{driver: [drivers held out with it]}``: leave one driver out, or k-fold by driver above ``kfold_above``.

    With more than ``kfold_above`` drivers, the sorted drivers are dealt round-robin into
    ``folds`` folds (driver ``i`` into fold ``i mod folds``), so each fit leaves out a
    whole fold and the study pays ``folds`` fits instead of one per driver.

    Examples
    --------
    >>> driver_folds(["a", "b", "c"])
    {'a': ['a'], 'b': ['b'], 'c': ['c']}
    >>> driver_folds(["a", "b", "c", "d", "e"], kfold_above=4, folds=2)
    {'a': ['a', 'c', 'e'], 'b': ['b', 'd'], 'c': ['a', 'c', 'e'], 'd': ['b', 'd'], 'e': ['a', 'c', 'e']}
    """
    drivers = sorted(drivers)
    if kfold_above is None or len(drivers) <= kfold_above:
        return {d: [d] for d in drivers}
    k = min(int(folds), len(drivers))
    fold = {d: i % k for i, d in enumerate(drivers)}
    return {d: [e for e in drivers if fold[e] == fold[d]] for d in drivers}


def run_groups(runs, kfold_above=None, folds=10):
    """``{kind: {name: [run_id, ...]}}`` for the per-driver, per-dataset and leave-out fits, and the held-out sets.

    The leave-out fits are named by their held-out drivers joined with ``+`` (one driver
    without k-fold); :func:`fit_groups` files each under every driver it leaves out.
    """
    drivers = sorted(runs.driver.unique())
    by = {"drivers": {d: sorted(runs[runs.driver == d].run_id.unique()) for d in drivers},
          "datasets": {Path(s).name: sorted(runs[runs.source == s].run_id.unique()) for s in sorted(runs.source.unique())}}
    held = driver_folds(drivers, kfold_above, folds) if len(drivers) > 1 else {}
    by["leave_one_driver_out"] = {"+".join(h): sorted(runs[~runs.driver.isin(h)].run_id.unique())
                                  for h in {tuple(h): None for h in held.values()}}
    return by, held


def unseen_folds(held, seen):
    """The drivers whose leave-out fold holds no driver of ``seen``: a fold the pooled model already is.

    ``held`` is :func:`driver_folds`' ``{driver: [drivers held out with it]}``; ``seen`` the drivers that a
    family of models was fitted to (the spacing models: the drivers with positions).  No model of the family
    saw a fold of other drivers, so the fold needs no leave-out model of its own: the pooled one is it.

    Examples
    --------
    >>> sorted(unseen_folds({"a": ["a"], "b": ["b"], "x": ["x"]}, seen={"a", "b"}))
    ['x']
    >>> sorted(unseen_folds({"a": ["a", "x"], "x": ["a", "x"], "b": ["b"]}, seen={"a", "b"}))
    []
    """
    seen = set(seen)
    return {d for d, h in held.items() if not seen.intersection(h)}
