"""Several drivers' humans in one lockstep batch: per-rollout ARX coefficients, GPs and spacing inputs.

With many drivers, leave-one-driver-out is k-fold (``identify.groups.kfold_above``): the drivers of a
fold face one controller, but each is its own plant.  A task that batches only one driver's rollouts
has a couple of them (200 rollouts over 100 drivers), and a lockstep batch of two pays the per-step cost
of the controller call for two; a task of a fold's drivers together is one batch again.

The classes here stand in for the single model that :class:`pipeline.mpc.plant.Plant` takes (its
``arx``, ``gp`` and ``spacing``), one column per rollout.  The arithmetic of each rollout is the
single model's, element by element: the ARX recursion (:func:`pipeline.hv.arx.recursion`) with an
array of coefficients instead of a float, each GP evaluated at its own rollouts' states only (a
GP's prediction at a state does not depend on the other states, ``rowwise``), so a rollout's numbers
are those of a batch of its own driver alone, bit for bit (``tests/test_distribute.py``).
"""

import numpy as np

from pipeline.gp.grid import GriddedGP, off_grid, with_prior
from pipeline.hv.arx import ORDER, recursion


class MixedARX:
    """Eq. (3) with per-rollout coefficients: ``c`` and ``b`` are ``ORDER`` arrays of shape (B,).

    Examples
    --------
    >>> from pipeline.hv.arx import ARX
    >>> a, b = ARX(c=(-0.5, 0, 0, 0), b=(0.5, 0, 0, 0)), ARX(c=(-0.25, 0, 0, 0), b=(0.75, 0, 0, 0))
    >>> m = MixedARX([a, b])
    >>> m.step([np.ones(2)] * 4, [np.ones(2)] * 4).tolist() == [a.step([1.0] * 4, [1.0] * 4), b.step([1.0] * 4, [1.0] * 4)]
    True
    """

    def __init__(self, models):
        self.c = tuple(np.array([m.c[i] for m in models]) for i in range(ORDER))
        self.b = tuple(np.array([m.b[i] for m in models]) for i in range(ORDER))

    def step(self, vh_past, vl_past):
        return recursion(self.c, self.b, vh_past, vl_past)


class MixedGP:
    """The GPs of a batch's drivers: rollout ``r`` is predicted by ``gps[owner[r]]`` alone.

    Parameters
    ----------
    gps : sequence of PortableGP or GriddedGP
    owner : array_like of int, shape (B,)
        Each rollout's GP.
    """

    def __init__(self, gps, owner):
        self.gps = list(gps)
        self.owner = np.asarray(owner, dtype=int)
        self._rows = [np.flatnonzero(self.owner == k) for k in range(len(self.gps))]
        self.noise = np.array([float(g.noise) for g in self.gps])[self.owner]
        # tables that predict their prior off the grid (no exact GP there): one bounds check and one prior
        # for the whole batch, per rollout, instead of one per driver (most of a step's plant cost with many drivers)
        #: every GP a table that predicts its prior off the grid (the batch's fast path)
        self.tabulated = all(isinstance(g, GriddedGP) and g.gp is None for g in self.gps)
        if self.tabulated:
            self._lo = np.array([g.bounds[0] for g in self.gps])[self.owner]
            self._hi = np.array([g.bounds[1] for g in self.gps])[self.owner]
            self._prior = (np.array([g.mean_constant for g in self.gps])[self.owner],
                           np.array([g.prior_var for g in self.gps])[self.owner])

    def predict(self, a, include_noise=False, rowwise=False):
        a = np.atleast_2d(np.asarray(a, dtype=float))
        if len(a) != len(self.owner):
            raise ValueError(f"{len(a)} states for a batch of {len(self.owner)} rollouts")
        mean, var = np.empty(len(a)), np.empty(len(a))
        if not self.tabulated:
            for gp, rows in zip(self.gps, self._rows):
                mean[rows], var[rows] = gp.predict(a[rows], include_noise=include_noise, rowwise=rowwise)
            return mean, var
        # GriddedGP.predict of each driver's rows, element by element: its table, its prior off its grid, its noise
        x, y = a[:, 0].copy(), a[:, 1].copy()
        for gp, rows in zip(self.gps, self._rows):
            mean[rows], var[rows] = gp.interpolate(x[rows], y[rows])
        return with_prior(mean, var, off_grid(a, self._lo, self._hi), *self._prior,
                          self.noise if include_noise else None)


class MixedSpacing:
    """The spacing inputs of a batch's drivers (:class:`pipeline.hv.spacing.DiscreteHuman`'s ``s``, ``g0``, ``h``),
    one column per rollout."""

    def __init__(self, models):
        self.s = tuple(np.array([m.s[i] for m in models]) for i in range(ORDER))
        self.g0 = np.array([float(m.g0) for m in models])
        self.h = np.array([float(m.h) for m in models])


def humans(models, load_gp):
    """``(arx, gp, spacing, follower)`` for :class:`pipeline.mpc.plant.Plant` of a batch whose rollout ``r`` follows
    ``models[r]`` (:class:`pipeline.montecarlo.plants.HVModel`); ``load_gp(model)`` gives a model's GP.

    One model for every rollout gives that model's own objects; several, the ``Mixed`` stand-ins (of humans of
    eq. 3; a car-following human, ``follower``, is one model's).
    """
    distinct = list(dict.fromkeys(models))
    if len(distinct) == 1:
        m = distinct[0]
        return m.arx(), load_gp(m), m.spacing(), m.car_following()
    if any(m.follower is not None for m in distinct):
        raise ValueError("a batch of several drivers mixes in a car-following human: "
                         + ", ".join(m.name for m in distinct))
    spacings = [m.spacing() for m in models]
    if any(s is None for s in spacings) and not all(s is None for s in spacings):
        raise ValueError("a batch mixes humans who answer the gap with humans who do not: "
                         + ", ".join(m.name for m in distinct))
    if any(m.gp_dir is None for m in distinct):
        raise ValueError("a batch of several drivers needs every driver's GP: "
                         + ", ".join(m.name for m in distinct if m.gp_dir is None))
    index = {m: k for k, m in enumerate(distinct)}
    gp = MixedGP([load_gp(m) for m in distinct], [index[m] for m in models])
    return (MixedARX([m.arx() for m in models]), gp,
            None if spacings[0] is None else MixedSpacing(spacings), None)
