"""Compiled evaluation of an SE-kernel GP's mean, its derivatives and its variance at many inputs.

The QP MPC (:mod:`pipeline.mpc.qp`) linearises the GP mean of eq. (21e) at the
``N`` horizon inputs of every rollout at every step, and again after each QP
of an SQP iteration: a few hundred small evaluations per second per rollout,
where numpy's per-call overhead would cost more than the arithmetic.  Compiled
loops (numba, cached on disk) do them in one call.

Inputs are in lengthscale units (``a' = a / l``, ``Z' = Z / l``) and the weights
carry the outputscale (``w' = sigma_f^2 w``), so ``k = exp(-|a' - Z'|^2 / 2)`` and

.. math::
    \\mu = c + \\sum_m w'_m k_m, \\qquad
    \\partial_{a'} \\mu = -\\sum_m w'_m k_m (a' - Z'_m), \\qquad
    \\partial^2_{a'} \\mu = \\sum_m w'_m k_m ((a' - Z'_m)(a' - Z'_m)^T - I),

and the latent variance ``prior - k^T A' k`` with ``A' = sigma_f^4 A``
(:mod:`pipeline.gp.portable`).  ``tests/test_qp.py`` checks them against
:class:`~pipeline.gp.portable.PortableGP` and finite differences.
"""

import numpy as np
from numba import njit


@njit(cache=True)
def se_point(a0, a1, Zs, w, k, out):
    """The mean's kernel sum, gradient and Hessian terms at one input ``(a0, a1)``.

    Fills ``k`` (m,) with ``exp(-|a' - Z'_m|^2 / 2)`` and ``out`` (6,) with
    ``sum w' k``, the gradient (2) and the Hessian entries ``h00, h01, h11`` (without the constant)."""
    s0 = g0 = g1 = h00 = h01 = h11 = 0.0
    for j in range(Zs.shape[0]):
        d0 = a0 - Zs[j, 0]
        d1 = a1 - Zs[j, 1]
        kj = np.exp(-0.5 * (d0 * d0 + d1 * d1))
        k[j] = kj
        kw = kj * w[j]
        s0 += kw
        g0 -= kw * d0
        g1 -= kw * d1
        h00 += kw * d0 * d0
        h01 += kw * d0 * d1
        h11 += kw * d1 * d1
    out[0] = s0
    out[1] = g0
    out[2] = g1
    out[3] = h00 - s0
    out[4] = h01
    out[5] = h11 - s0


@njit(cache=True)
def quad(A, k):
    """``k^T A k`` for a symmetric ``A``."""
    m = k.shape[0]
    q = 0.0
    for j in range(m):
        t = 0.5 * A[j, j] * k[j]
        for i in range(j + 1, m):
            t += A[j, i] * k[i]
        q += 2.0 * k[j] * t
    return q


@njit(cache=True)
def se_gp(a, Zs, w, c, A, prior, want_var):
    """Mean, gradient, Hessian and (with ``want_var``) latent variance at the inputs ``a`` (n, 2).

    Parameters
    ----------
    a : ndarray (n, 2)
        Inputs in lengthscale units.
    Zs : ndarray (m, 2)
        Support points in lengthscale units.
    w : ndarray (m,)
        Mean weights times the outputscale.
    c : float
        Mean constant.
    A : ndarray (m, m)
        Variance matrix times the outputscale squared (ignored unless ``want_var``).
    prior : float
        Prior variance (outputscale plus jitter).
    want_var : bool

    Returns
    -------
    mean : ndarray (n,)
    grad : ndarray (n, 2)
    hess : ndarray (n, 2, 2)
    var : ndarray (n,)
        Latent variance, clipped at 0 (zeros unless ``want_var``).
    """
    n, m = a.shape[0], Zs.shape[0]
    mean = np.empty(n)
    grad = np.empty((n, 2))
    hess = np.empty((n, 2, 2))
    var = np.zeros(n)
    k = np.empty(m)
    out = np.empty(6)
    for i in range(n):
        se_point(a[i, 0], a[i, 1], Zs, w, k, out)
        mean[i] = c + out[0]
        grad[i, 0], grad[i, 1] = out[1], out[2]
        hess[i, 0, 0], hess[i, 0, 1], hess[i, 1, 0], hess[i, 1, 1] = out[3], out[4], out[4], out[5]
        if want_var:
            v = prior - quad(A, k)
            var[i] = v if v > 0.0 else 0.0
    return mean, grad, hess, var
