"""The ARX human-response model, eq. (3) of the paper.

This module holds the only implementation of the ARX recursion in the code
base.  Identification, GP discrepancy data, the MPC prediction (with CasADi
symbols) and the closed-loop plant all call :func:`recursion` (through :meth:`ARX.step`,
or compiled by numba: the free runs of :mod:`pipeline.hv.freerun`, the controller's filter).
"""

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
        (:func:`pipeline.hv.freerun.columns`, the same floats as :meth:`simulate_python`).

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
        (:func:`pipeline.hv.freerun.columns`), with the same operations in the same order as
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
        from pipeline.hv.freerun import columns

        lengths = [len(u) for u in v_leaders]
        u = np.zeros((max(lengths, default=0), len(lengths)))
        for j, trace in enumerate(v_leaders):
            u[:lengths[j], j] = trace
        out = columns(self.c, self.b, u)[0]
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
