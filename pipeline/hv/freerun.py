"""Free runs of eq. (3), compiled: the loop over samples in machine code, the recursion still
:func:`pipeline.hv.arx.recursion`.

Identification simulates the ARX model once per residual evaluation, thousands of times per fit
(a driver's three runs are 5,400 samples), and a Python loop over the samples was most of its
time.  :func:`columns` runs that loop with numba, its columns (traces, or a trace under several models)
side by side, calling the same :func:`~pipeline.hv.arx.recursion` compiled: the same
additions and products in the same order, so the same floats as the Python loop, bit for bit
(numba does not reorder or fuse floating-point operations unless asked to, and nothing here asks).
:meth:`pipeline.hv.arx.ARX.simulate` and :func:`pipeline.hv.spacing.free_run` call it; numba is
imported with this module, when a free run is first asked for.
"""

import numpy as np
from numba import njit

from pipeline.hv.arx import recursion
from pipeline.hv.spacing import error

_recursion = njit(cache=True)(recursion)
_error = njit(cache=True)(error)


@njit(cache=True)
def _columns(c, b, s, g0, h, p0, vl, pl, half, gain):
    n, m = vl.shape
    v_out = np.empty((n, m))
    p_out = np.empty((n, m))
    vh = np.zeros((4, m))       # v^H_{k-1} .. v^H_{k-4} of each column
    ul = np.zeros((4, m))       # v^{N_a}_{k-1} ..
    e = np.zeros((4, m))        # spacing errors e_{k-1} ..
    p = 0.0 + p0
    for k in range(n):          # the samples in order; the columns, independent, side by side
        for j in range(m):
            past_h = (vh[0, j], vh[1, j], vh[2, j], vh[3, j])
            past_l = (ul[0, j], ul[1, j], ul[2, j], ul[3, j])
            cj = (c[0, j], c[1, j], c[2, j], c[3, j])
            bj = (b[0, j], b[1, j], b[2, j], b[3, j])
            if gain:
                y = _recursion(cj, bj, past_h, past_l, (s[0, j], s[1, j], s[2, j], s[3, j]),
                               (e[0, j], e[1, j], e[2, j], e[3, j]))
            else:
                y = _recursion(cj, bj, past_h, past_l)
            if k:
                p[j] = p[j] + half * (past_h[0] + y)
            v_out[k, j] = y
            p_out[k, j] = p[j]
            vh[3, j], vh[2, j], vh[1, j], vh[0, j] = past_h[2], past_h[1], past_h[0], y
            ul[3, j], ul[2, j], ul[1, j], ul[0, j] = past_l[2], past_l[1], past_l[0], vl[k, j]
            if gain:
                e[3, j], e[2, j], e[1, j] = e[2, j], e[1, j], e[0, j]
                e[0, j] = _error(pl[k, j] - p[j], y, g0[j], h[j])
    return v_out, p_out


def columns(c, b, v_leader, s=None, g0=0.0, h=0.0, p_leader=None, p_h0=0.0, dt=0.0):
    """Free runs of eq. (3) from rest, one per column of ``v_leader``; with ``s``, the spacing input of
    :func:`pipeline.hv.spacing.free_run` (which documents the arguments).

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

    Returns
    -------
    v_h, p_h : ndarray, shape (n, m)

    Examples
    --------
    >>> v, _ = columns([-0.5, 0, 0, 0], [0.5, 0, 0, 0], np.ones((3, 1)))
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
    return _columns(per_column(c), per_column(b), per_column(0.0 if s is None else s), array(g0, (m,)), array(h, (m,)),
                    array(p_h0, (m,)), array(vl, (n, m)), array(vl if p_leader is None else p_leader, (n, m)),
                    float(0.5 * dt), gain)
