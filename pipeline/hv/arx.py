"""The ARX human-response model, eq. (3) of the paper.

This module holds the only implementation of the ARX recursion in the code
base.  Identification, GP discrepancy data, the MPC prediction (with CasADi
symbols) and the closed-loop plant all call :func:`recursion` (through :meth:`ARX.step`,
or compiled by numba: the free runs of :func:`free_run_columns`, the controller's filter).
"""

import functools
from dataclasses import dataclass

import numpy as np

ORDER = 4


def recursion(c, b, vh_past, vl_past, s=None, e_past=None):
    """The right-hand side of eq. (3): ``sum b_i vl_past[i-1] - sum c_i vh_past[i-1]``.

    The one place the recursion is written.  :meth:`ARX.step` calls it with the
    model's coefficients; a batch of models (e.g. the parameter sets of an
    identification's finite differences, :mod:`pipeline.hv.spacing`) calls it
    with arrays of coefficients, one column per model.

    Parameters
    ----------
    c, b : sequence of 4
        Coefficients (floats, or arrays broadcasting against the histories).
    vh_past, vl_past : sequence of 4
        Histories, newest first (floats, arrays or CasADi symbols).
    s, e_past : sequence of 4, optional
        The exogenous spacing input of :mod:`pipeline.hv.spacing`: its coefficients
        and the spacing errors ``e_{k-1}..e_{k-4}``.  Left out, eq. (3) as printed.

    Returns
    -------
    value
        ``v^H_k``.
    """
    y = (
        b[0] * vl_past[0] + b[1] * vl_past[1] + b[2] * vl_past[2] + b[3] * vl_past[3]
        - c[0] * vh_past[0] - c[1] * vh_past[1] - c[2] * vh_past[2] - c[3] * vh_past[3]
    )
    if s is None:
        return y
    return y + (s[0] * e_past[0] + s[1] * e_past[1] + s[2] * e_past[2] + s[3] * e_past[3])


def spacing_error(gap, v_h, g0, h):
    """The spacing error ``e = gap - g0 - h v_H`` (m): the one formula the free run, the plant and the simulator use
    (:mod:`pipeline.hv.spacing`'s ``error``).

    Examples
    --------
    >>> spacing_error(25.0, 10.0, g0=5.0, h=1.5)
    5.0
    """
    return gap - g0 - h * v_h


def _columns(c, b, s, g0, h, p0, vl, pl, half, gain, v0, u0, floor):
    n, m = vl.shape
    v_out = np.empty((n, m))
    p_out = np.empty((n, m))
    vh = np.zeros((4, m))       # v^H_{k-1} .. v^H_{k-4} of each column
    ul = np.zeros((4, m))       # v^{N_a}_{k-1} ..
    e = np.zeros((4, m))        # spacing errors e_{k-1} ..
    for i in range(4):          # the histories before the first sample: at rest, or a recorded steady state
        for j in range(m):
            vh[i, j] = v0[j]
            ul[i, j] = u0[j]
    p = 0.0 + p0
    for k in range(n):          # the samples in order; the columns, independent, side by side
        for j in range(m):
            past_h = (vh[0, j], vh[1, j], vh[2, j], vh[3, j])
            past_l = (ul[0, j], ul[1, j], ul[2, j], ul[3, j])
            cj = (c[0, j], c[1, j], c[2, j], c[3, j])
            bj = (b[0, j], b[1, j], b[2, j], b[3, j])
            if gain:
                y = _compiled_recursion(cj, bj, past_h, past_l, (s[0, j], s[1, j], s[2, j], s[3, j]),
                                        (e[0, j], e[1, j], e[2, j], e[3, j]))
            else:
                y = _compiled_recursion(cj, bj, past_h, past_l)
            if y < floor:       # a car that does not reverse (floor 0), or none (-inf)
                y = floor
            if k:
                p[j] = p[j] + half * (past_h[0] + y)
            v_out[k, j] = y
            p_out[k, j] = p[j]
            vh[3, j], vh[2, j], vh[1, j], vh[0, j] = past_h[2], past_h[1], past_h[0], y
            ul[3, j], ul[2, j], ul[1, j], ul[0, j] = past_l[2], past_l[1], past_l[0], vl[k, j]
            if gain:
                e[3, j], e[2, j], e[1, j] = e[2, j], e[1, j], e[0, j]
                e[0, j] = _compiled_error(pl[k, j] - p[j], y, g0[j], h[j])
    return v_out, p_out


@functools.cache
def compiled():
    """``(recursion, spacing_error, columns)``: :func:`recursion`, :func:`spacing_error` and :func:`_columns` compiled
    by numba (imported here, on the first call), once per process.

    The same functions, compiled: the same operations in the same order as in Python (numba does not reorder or
    fuse floating-point operations unless asked to, and nothing here asks).  The free runs and the controller's
    filter (:mod:`pipeline.mpc.observer`) call these.
    """
    from numba import njit

    global _compiled_recursion, _compiled_error   # the names _columns calls, resolved when it is compiled
    _compiled_recursion, _compiled_error = njit(cache=True)(recursion), njit(cache=True)(spacing_error)
    return _compiled_recursion, _compiled_error, njit(cache=True)(_columns)


def free_run_columns(c, b, v_leader, s=None, g0=0.0, h=0.0, p_leader=None, p_h0=0.0, dt=0.0, v_h0=0.0, v_l0=0.0,
                     floor=-np.inf):
    """Free runs of eq. (3) from rest, one per column of ``v_leader``; with ``s``, the spacing input of
    :func:`pipeline.hv.spacing.free_run` (which documents the arguments).

    From rest, every history before the first sample is zero (the paper's convention).  A run recorded at speed
    starts from a steady state instead: the HV's velocity history ``v_h0``, the velocity ahead's ``v_l0`` (the
    input that holds ``v_h0``: ``v_h0`` itself for a unit gain) and zero spacing errors.  ``floor`` bounds each
    output from below (0: a car that stops but does not reverse); the default bounds nothing.

    Parameters
    ----------
    c, b : array_like, shape (4,) or (4, m)
        ARX coefficients, one column per column of ``v_leader`` (or the same for all).
    v_leader : array_like, shape (n, m)
        The velocity ahead of each column.
    s : array_like, shape (4,) or (4, m), optional
        The spacing input's coefficients; ``None`` or all zero: eq. (3) as printed.
    g0, h, p_h0 : float or array_like, shape (m,)
    p_leader : array_like, shape (n, m), optional
        Needed with a non-zero ``s``.
    dt : float
        Sample time (the HV's position is the trapezoid of its velocity).
    v_h0, v_l0 : float or array_like, shape (m,)
        The histories before the first sample (0: from rest).
    floor : float

    Returns
    -------
    v_h, p_h : ndarray, shape (n, m)

    Examples
    --------
    >>> v, _ = free_run_columns([-0.5, 0, 0, 0], [0.5, 0, 0, 0], np.ones((3, 1)))
    >>> v[:, 0].tolist()
    [0.0, 0.5, 0.75]
    """
    def array(x, shape):   # C-ordered, writable float64 of ``shape``: one compiled signature for every caller
        return np.require(np.broadcast_to(np.asarray(x, dtype=float), shape), np.float64, ["C", "A", "W"])

    vl = np.asarray(v_leader, dtype=float)
    n, m = vl.shape

    def per_column(x):   # (4,) or (4, m) -> (4, m)
        x = np.asarray(x, dtype=float)
        return array(x.reshape(4, -1) if x.ndim else x, (4, m))

    gain = s is not None and bool(np.any(np.asarray(s, dtype=float) != 0.0))
    return compiled()[2](per_column(c), per_column(b), per_column(0.0 if s is None else s), array(g0, (m,)),
                         array(h, (m,)), array(p_h0, (m,)), array(vl, (n, m)),
                         array(vl if p_leader is None else p_leader, (n, m)), float(0.5 * dt), gain,
                         array(v_h0, (m,)), array(v_l0, (m,)), float(floor))


@dataclass(frozen=True)
class ARX:
    r"""Fourth-order ARX model of the HV velocity, eq. (3).

    .. math::
        v^H_k = -\sum_{i=1}^4 c_i v^H_{k-i} + \sum_{i=1}^4 b_i v^{N_a}_{k-i}

    Parameters
    ----------
    c : sequence of 4 float
        Denominator coefficients c1..c4 of eq. (2) (monic, leading 1 dropped).
    b : sequence of 4 float
        Numerator coefficients b1..b4 of eq. (2).

    Examples
    --------
    >>> m = ARX(c=(-0.5, 0.0, 0.0, 0.0), b=(0.5, 0.0, 0.0, 0.0))
    >>> m.step([0.0] * 4, [1.0] * 4)
    0.5
    """

    c: tuple
    b: tuple

    def __post_init__(self):
        c = tuple(float(x) for x in self.c)
        b = tuple(float(x) for x in self.b)
        if len(c) != ORDER or len(b) != ORDER:
            raise ValueError(f"ARX needs {ORDER} c and {ORDER} b coefficients, got {len(c)} and {len(b)}")
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "b", b)

    def step(self, vh_past, vl_past):
        """One step of eq. (3).

        Parameters
        ----------
        vh_past : sequence of 4
            HV velocities ``(v^H_{k-1}, v^H_{k-2}, v^H_{k-3}, v^H_{k-4})``, newest first.
        vl_past : sequence of 4
            Velocities of the vehicle ahead ``(v^{N_a}_{k-1}, ..., v^{N_a}_{k-4})``.

        Returns
        -------
        value
            ``v^H_k``; floats, numpy arrays and CasADi symbols all work, since only
            ``+`` and ``*`` are used.
        """
        return recursion(self.c, self.b, vh_past, vl_past)

    def simulate(self, v_leader, correction=None):
        """Open-loop (free-run) simulation driven by the leader velocity.

        Histories before the first sample are zero, the paper's convention for
        runs that start at rest.  Without ``correction`` the loop is compiled
        (:func:`free_run_columns`, the same floats as :meth:`simulate_python`).

        Parameters
        ----------
        v_leader : array_like, shape (n,)
            Velocity of the vehicle ahead of the human, on the model's grid.
        correction : callable, optional
            ``correction(k, vh_prev, vl_prev) -> float`` added to each ARX output,
            e.g. the GP mean of eq. (9b) evaluated on the model's own history.

        Returns
        -------
        ndarray, shape (n,)
            Simulated HV velocity.

        Examples
        --------
        >>> m = ARX(c=(-0.5, 0.0, 0.0, 0.0), b=(0.5, 0.0, 0.0, 0.0))
        >>> m.simulate([1.0, 1.0, 1.0]).tolist()
        [0.0, 0.5, 0.75]
        """
        if correction is not None:
            return self.simulate_python(v_leader, correction)
        return self.simulate_batch([v_leader])[0]

    def simulate_python(self, v_leader, correction=None):
        """:meth:`simulate` as a Python loop over the samples, calling :meth:`step` (and ``correction``) at each."""
        u = np.asarray(v_leader, dtype=float).tolist()
        out = [0.0] * len(u)
        vh = [0.0] * ORDER
        vl = [0.0] * ORDER
        for k, uk in enumerate(u):
            yk = self.step(vh, vl)
            if correction is not None:
                yk += correction(k, vh[0], vl[0])
            out[k] = yk
            vh = [yk, vh[0], vh[1], vh[2]]
            vl = [uk, vl[0], vl[1], vl[2]]
        return np.asarray(out)

    def simulate_batch(self, v_leaders):
        """:meth:`simulate` of several traces at once (no correction), compiled, one trace after the other.

        Each trace runs the recursion of :meth:`step` in its own column of a padded array
        (:func:`free_run_columns`), with the same operations in the same order as
        :meth:`simulate_python`: the same floats, bit for bit.

        Parameters
        ----------
        v_leaders : sequence of array_like
            Velocity of the vehicle ahead of each trace.

        Returns
        -------
        list of ndarray
            Each trace's simulated HV velocity.

        Examples
        --------
        >>> m = ARX(c=(-0.5, 0.0, 0.0, 0.0), b=(0.5, 0.0, 0.0, 0.0))
        >>> [v.tolist() for v in m.simulate_batch([[1.0, 1.0, 1.0], [2.0]])]
        [[0.0, 0.5, 0.75], [0.0]]
        """
        lengths = [len(u) for u in v_leaders]
        u = np.zeros((max(lengths, default=0), len(lengths)))
        for j, trace in enumerate(v_leaders):
            u[:lengths[j], j] = trace
        out = free_run_columns(self.c, self.b, u)[0]
        return [out[:n, j].copy() for j, n in enumerate(lengths)]

    def simulate_many(self, v_leaders):
        """:meth:`simulate` of each trace (:meth:`simulate_batch`).

        Examples
        --------
        >>> m = ARX(c=(-0.5, 0.0, 0.0, 0.0), b=(0.5, 0.0, 0.0, 0.0))
        >>> [v.tolist() for v in m.simulate_many([[1.0, 1.0], [2.0]])]
        [[0.0, 0.5], [0.0]]
        """
        return self.simulate_batch(v_leaders)

    def to_dict(self):
        return {"c": list(self.c), "b": list(self.b)}

    @classmethod
    def from_dict(cls, d):
        return cls(c=d["c"], b=d["b"])
