"""The curvature of the GP-MPC's Lagrangian, and a positive definite stand-in where it is not (compiled).

The SQP's QP takes the Lagrangian's Hessian ``W = H + C``: ``H`` the cost's, ``C`` the HV-gap constraints'
curvature weighted by their multipliers (:func:`curvature`).  Where ``W`` is not positive definite (a
Cholesky factorisation fails, :func:`positive_definite`), :func:`convexified` moves it toward the version with
each stage's GP Hessian replaced by its positive semidefinite part (:func:`convex_curvature`), as far as needed.

References
----------
J. Nocedal, S. J. Wright, *Numerical Optimization*, 2nd ed., Springer, 2006, sec. 3.4 (modified Hessians)
and sec. 18.1 (the SQP's Lagrangian Hessian).
"""

import numpy as np
from numba import njit


@njit(cache=True)
def curvature(hess, mu, RaX, T):
    """``sum_i mu_i nabla^2_x (-c_i) = T sum_j kappa_j RaX_j hess_j RaX_j^T`` (B, nx, nx), ``kappa_j = sum_{i>=j} mu_i``."""
    return _curvature(hess, mu, RaX, T, False)


@njit(cache=True)
def convex_curvature(hess, mu, RaX, T):
    """:func:`curvature` with each stage's ``hess_j`` replaced by its positive semidefinite part (its negative
    eigenvalue set to 0): ``H`` plus this is positive definite, with ``H``'s least eigenvalue or more."""
    return _curvature(hess, mu, RaX, T, True)


@njit(cache=True)
def psd_part(h00, h01, h10, h11):
    """The positive semidefinite part of the 2x2 ``[[h00, h01], [h10, h11]]`` (symmetrised), ``(p00, p01, p11)``.

    Examples
    --------
    >>> psd_part(1.0, 0.0, 0.0, -2.0)
    (1.0, 0.0, 0.0)
    """
    b = 0.5 * (h01 + h10)
    m, d = 0.5 * (h00 + h11), 0.5 * (h00 - h11)
    r = np.sqrt(d * d + b * b)
    hi, lo = m + r, m - r
    if lo >= 0.0:
        return h00, b, h11
    if hi <= 0.0:
        return 0.0, 0.0, 0.0
    # the eigenvector of ``hi``: (b, hi - h00) or (hi - h11, b), whichever is the longer (both when b == 0, d != 0)
    u0, u1 = b, hi - h00
    v0, v1 = hi - h11, b
    if v0 * v0 + v1 * v1 > u0 * u0 + u1 * u1:
        u0, u1 = v0, v1
    n2 = u0 * u0 + u1 * u1
    s = hi / n2
    return s * u0 * u0, s * u0 * u1, s * u1 * u1


@njit(cache=True)
def _curvature(hess, mu, RaX, T, convex):
    B, N = mu.shape
    nx = RaX.shape[0]
    C = np.zeros((B, nx, nx))
    for b in range(B):
        kappa = 0.0
        for j in range(N - 1, -1, -1):
            kappa += mu[b, j]
            if kappa == 0.0:
                continue
            s = T * kappa
            h00, h01, h10, h11 = hess[b, j, 0, 0], hess[b, j, 0, 1], hess[b, j, 1, 0], hess[b, j, 1, 1]
            if convex:
                h00, h01, h11 = psd_part(h00, h01, h10, h11)
                h10 = h01
            for p in range(nx):
                u0 = s * (h00 * RaX[p, 2 * j] + h10 * RaX[p, 2 * j + 1])
                u1 = s * (h01 * RaX[p, 2 * j] + h11 * RaX[p, 2 * j + 1])
                if u0 == 0.0 and u1 == 0.0:
                    continue
                for q in range(nx):
                    C[b, p, q] += u0 * RaX[q, 2 * j] + u1 * RaX[q, 2 * j + 1]
    return C


@njit(cache=True)
def convexified(H, C, Cp, floor, W, halvings=8):
    """A positive definite stand-in for the indefinite ``H + C``: ``W = H + Cp + t (C - Cp)`` with ``Cp`` the
    stages' semidefinite parts (:func:`convex_curvature`) and ``t`` in [0, 1) the largest of a bisection
    (``halvings`` steps) for which ``W - floor I`` is positive definite: as much of the negative curvature as
    keeps every eigenvalue at ``floor`` or above (``t = 0``, ``H + Cp``, always does for ``floor`` below
    ``H``'s least eigenvalue).  Fills ``W``; returns ``t``."""
    n = H.shape[0]
    lo, hi = 0.0, 1.0
    for _ in range(halvings):
        t = 0.5 * (lo + hi)
        for p in range(n):
            for q in range(n):
                W[p, q] = H[p, q] + Cp[p, q] + t * (C[p, q] - Cp[p, q])
            W[p, p] -= floor
        if positive_definite(W):
            lo = t
        else:
            hi = t
    for p in range(n):
        for q in range(n):
            W[p, q] = H[p, q] + Cp[p, q] + lo * (C[p, q] - Cp[p, q])
    return lo


@njit(cache=True)
def positive_definite(W):
    """Whether the symmetric ``W`` is positive definite: a Cholesky factorisation that meets no pivot <= 0."""
    n = W.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = W[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            v = W[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / L[j, j]
    return True
