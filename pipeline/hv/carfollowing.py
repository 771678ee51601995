r"""Classical car-following models as comparison humans: IDM, Gipps and OVM, and their free runs.

Each model gives the follower's acceleration from its net gap ``s`` to the vehicle ahead, its speed ``v`` and
the speed ahead ``v_l``:

IDM (Treiber, Hennecke and Helbing, *Congested traffic states in empirical observations and microscopic
simulations*, Phys. Rev. E 62, 2000):

.. math::
    a = a_{max}\left[1 - (v/v_0)^\delta - (s^*/s)^2\right], \qquad
    s^* = s_0 + \max\left(0,\; v T + \frac{v (v - v_l)}{2\sqrt{a_{max} b}}\right).

Gipps (*A behavioural car-following model for computer simulation*, Transp. Res. B 15, 1981): the speed the
driver wants after its reaction time ``tau``, the lower of free acceleration and the speed from which it can
still stop behind a leader braking at ``b_hat``,

.. math::
    v_a = v + 2.5\, a\, \tau (1 - v/V) \sqrt{0.025 + v/V}, \qquad
    v_b = -b\tau + \sqrt{b^2\tau^2 + b\,(2 (s - s_0) - v\tau + v_l^2/\hat b)},

reached over ``tau``: ``a = (min(v_a, v_b) - v) / tau`` (the acceleration form in which the published
calibrations of the NGSIM benchmark simulate it at 0.1 s).

OVM (Bando, Hasebe, Nakayama, Shibata and Sugiyama, *Dynamical model of traffic congestion and numerical
simulation*, Phys. Rev. E 51, 1995): ``a = kappa (V(s) - v)`` with the optimal velocity
``V(s) = v_max [tanh((s - s_c)/w) + tanh(s_c/w)] / (1 + tanh(s_c/w))`` (zero at standstill, ``v_max`` far away).

A free run (:func:`free_run`) integrates the acceleration by the ballistic update (Treiber and Kanagaraj,
*Comparing numerical integration schemes for time-continuous car-following models*, Physica A 419, 2015):
``x += v dt + a dt^2 / 2``, ``v += a dt``, and a car that would reverse within a step stops where it stands
still (``x -= v^2 / (2 a)``, ``v = 0``).  It starts from the run's recorded position and speed and is driven
by the recorded leader.
"""

import functools
from dataclasses import dataclass, fields

import numpy as np

#: the smallest gap the accelerations are evaluated at (m): a gap at or below zero is a collision, which the
#: scores count; the models' formulas only need to stay finite there
MIN_GAP = 1e-3


@dataclass(frozen=True)
class IDM:
    """Intelligent driver model; speeds m/s, accelerations m/s^2, gaps m, ``T`` s."""

    v0: float = 30.0
    T: float = 1.5
    a_max: float = 1.0
    b: float = 1.5
    s0: float = 2.0
    delta: float = 4.0

    KIND = 0
    #: calibration bounds (the published calibration's thetas lie inside them); ``delta`` is held at 4
    BOUNDS = {"v0": (5.0, 35.0), "T": (0.3, 3.0), "a_max": (0.1, 3.0), "b": (0.5, 4.0), "s0": (0.5, 6.0),
              "delta": (4.0, 4.0)}


@dataclass(frozen=True)
class Gipps:
    """Gipps' model in its acceleration form; ``b`` and ``b_hat`` are braking magnitudes (positive)."""

    a: float = 1.5
    V: float = 30.0
    tau: float = 1.0
    b: float = 2.5
    b_hat: float = 2.0
    s0: float = 2.0

    KIND = 1
    BOUNDS = {"a": (0.1, 3.0), "V": (5.0, 35.0), "tau": (0.3, 3.0), "b": (0.5, 5.0), "b_hat": (2.0, 2.0),
              "s0": (0.5, 6.0)}


@dataclass(frozen=True)
class OVM:
    """Optimal velocity model with a tanh optimal-velocity function."""

    kappa: float = 1.0
    v_max: float = 20.0
    s_c: float = 15.0
    w: float = 10.0

    KIND = 2
    BOUNDS = {"kappa": (0.1, 2.0), "v_max": (5.0, 35.0), "s_c": (1.0, 40.0), "w": (1.0, 30.0)}


MODELS = {"idm": IDM, "gipps": Gipps, "ovm": OVM}


def names(cls):
    """The parameter names of a model class, in order."""
    return tuple(f.name for f in fields(cls))


def as_array(model):
    return np.array([getattr(model, n) for n in names(type(model))], dtype=float)


def from_array(cls, x):
    return cls(*[float(v) for v in x])


def _acceleration(kind, th, s, v, vl):
    if s < MIN_GAP:
        s = MIN_GAP
    if kind == 0:       # IDM
        v0, T, a, b, s0, delta = th[0], th[1], th[2], th[3], th[4], th[5]
        star = s0 + max(0.0, v * T + v * (v - vl) / (2.0 * np.sqrt(a * b)))
        return a * (1.0 - (v / v0) ** delta - (star / s) ** 2)
    if kind == 1:       # Gipps
        a, V, tau, b, b_hat, s0 = th[0], th[1], th[2], th[3], th[4], th[5]
        r = max(v / V, 0.0)
        v_a = v + 2.5 * a * tau * (1.0 - r) * np.sqrt(0.025 + r)
        d = b * b * tau * tau + b * (2.0 * (s - s0) - v * tau + vl * vl / b_hat)
        v_b = -b * tau + np.sqrt(max(d, 0.0))
        return (min(v_a, v_b) - v) / tau
    kappa, v_max, s_c, w = th[0], th[1], th[2], th[3]   # OVM
    t = np.tanh(s_c / w)
    return kappa * (v_max * (np.tanh((s - s_c) / w) + t) / (1.0 + t) - v)


_accel = _acceleration   # the name _runs calls: this function, or its compiled twin once compiled() ran


def _runs(kind, th, v_leader, p_leader, x0, v0, n, dt):
    rows, m = v_leader.shape
    gap = np.full((rows, m), np.nan)
    speed = np.full((rows, m), np.nan)
    for j in range(m):
        x, v = x0[j], v0[j]
        for k in range(n[j]):
            s = p_leader[k, j] - x
            gap[k, j] = s
            speed[k, j] = v
            a = _accel(kind, th, s, v, v_leader[k, j])
            if v + a * dt < 0.0:    # stops within the step
                x -= 0.5 * v * v / a
                v = 0.0
            else:
                x += v * dt + 0.5 * a * dt * dt
                v += a * dt
    return gap, speed


@functools.cache
def compiled():
    """:func:`_runs` compiled by numba (imported here, on the first call), once per process."""
    from numba import njit

    global _accel
    _accel = njit(cache=True)(_acceleration)
    return njit(cache=True)(_runs)


def _batch(kind, th, s, v, vl):
    out = np.empty(len(s))
    for i in range(len(s)):
        out[i] = _accel(kind, th, s[i], v[i], vl[i])
    return out


@functools.cache
def _compiled_batch():
    from numba import njit

    compiled()   # _accel: the compiled acceleration
    return njit(cache=True)(_batch)


def accelerations(model, s, v, v_l):
    """The model's accelerations at gaps ``s``, speeds ``v`` and speeds ahead ``v_l`` (arrays of one shape), the
    formulas of :func:`free_run` (a closed-loop plant's car-following human, :class:`pipeline.mpc.plant.Plant`).

    Examples
    --------
    >>> m = IDM(v0=30.0, T=1.0, s0=2.0)
    >>> s_e = (2.0 + 10.0 * 1.0) / np.sqrt(1 - (10.0 / 30.0) ** 4)   # the equilibrium gap at 10 m/s: no acceleration
    >>> float(abs(accelerations(m, np.array([s_e]), np.array([10.0]), np.array([10.0]))[0])) < 1e-12
    True
    """
    shape = np.shape(s)
    flat = [np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), shape)).ravel() for x in (s, v, v_l)]
    return _compiled_batch()(type(model).KIND, as_array(model), *flat).reshape(shape)


def free_run(model, v_leader, p_leader, x0, v0, lengths, dt):
    """Free runs of one model behind recorded leaders, side by side.

    Parameters
    ----------
    model : IDM, Gipps or OVM
    v_leader, p_leader : ndarray, shape (n, m)
        The leader's speed and the position of its rear (so that ``p_leader - x`` is the net gap), one pair per
        column, padded after each pair's end.
    x0, v0 : ndarray, shape (m,)
        The follower's recorded position and speed at the first sample.
    lengths : ndarray of int, shape (m,)
        Samples of each pair.
    dt : float

    Returns
    -------
    gap, speed : ndarray, shape (n, m)
        The simulated net gap and follower speed at each sample (NaN after a pair's end).

    Examples
    --------
    >>> vl, pl = np.full((600, 1), 10.0), 30.0 + 10.0 * 0.1 * np.arange(600.0)[:, None]
    >>> gap, v = free_run(IDM(v0=30.0, T=1.0, s0=2.0), vl, pl, np.zeros(1), np.full(1, 10.0), np.array([600]), 0.1)
    >>> s_e = (2.0 + 10.0 * 1.0) / np.sqrt(1 - (10.0 / 30.0) ** 4)   # IDM's equilibrium gap at 10 m/s
    >>> bool(abs(gap[-1, 0] - s_e) < 0.01), bool(abs(v[-1, 0] - 10.0) < 1e-3)
    (True, True)
    """
    cls = type(model)
    return compiled()(cls.KIND, as_array(model), np.ascontiguousarray(v_leader, dtype=float),
                      np.ascontiguousarray(p_leader, dtype=float), np.asarray(x0, dtype=float),
                      np.asarray(v0, dtype=float), np.asarray(lengths, dtype=np.int64), float(dt))
