"""The GP-MPC's SQP line search on its exact-penalty (L1 and L2 slack) merit function (compiled).

The QP's step is taken as far as it lowers the merit ``phi(x) = cost(x) + l1 sum s + l2 sum s^2`` with the
slacks ``s`` that make every soft constraint hold (:func:`soft_violation`), halving it up to a fixed number of
times (:func:`line_search`, :func:`merit`).

References
----------
S.-P. Han, "A globally convergent method for nonlinear programming", J. Optim. Theory Appl. 22 (1977) 297-309
(the exact-penalty merit function of SQP); J. Nocedal, S. J. Wright, *Numerical Optimization*, 2nd ed.,
Springer, 2006, sec. 15.4 and 18.3.
"""

import numpy as np
from numba import njit

from pipeline.gp.kernels import se_point


@njit(cache=True)
def line_search(tg, x, xq, phi_at, full, f, lo, base, aM, gp, prob, halvings):
    """The SQP's step from ``x[b]`` to the QP solutions ``xq`` (n, nx) of the rollouts ``tg``, in place.

    Each step is halved (at most ``halvings`` times) until the exact-penalty objective (:func:`merit`) does
    not increase; ``x[tg]`` becomes the accepted points, ``phi_at[tg]`` the objective there (NaN: not yet
    known, computed) and ``full[tg]`` whether the QP's own solution was taken.  A rollout's step depends only
    on its own data, whatever the other rollouts' line searches do.  ``gp``, ``prob``: a
    :data:`~pipeline.mpc.sqp.records.GPRows` and a :data:`~pipeline.mpc.sqp.records.QPData`.
    """
    n, nx = xq.shape
    x_old = np.empty((n, nx))
    phi0, phi = np.empty(n), np.empty(n)
    alpha = np.ones(n)
    worse = np.zeros(n, dtype=np.bool_)
    trial = xq.copy()
    any_worse = False
    for r in range(n):
        b = tg[r]
        for q in range(nx):
            x_old[r, q] = x[b, q]
        if np.isnan(phi_at[b]):
            phi0[r] = merit(x_old[r:r + 1], aM[b:b + 1], f[b:b + 1], lo[b:b + 1], base[b:b + 1], gp, prob)[0]
        else:
            phi0[r] = phi_at[b]
        phi[r] = merit(xq[r:r + 1], aM[b:b + 1], f[b:b + 1], lo[b:b + 1], base[b:b + 1], gp, prob)[0]
        worse[r] = phi[r] > phi0[r] + 1e-12 * np.abs(phi0[r])
        any_worse = any_worse or worse[r]
    for _ in range(halvings):
        if not any_worse:
            break
        for r in range(n):      # only the steps that increased it: each rollout's numbers are its own
            if worse[r]:
                alpha[r] *= 0.5
                for q in range(nx):
                    trial[r, q] = x_old[r, q] + alpha[r] * (xq[r, q] - x_old[r, q])
        any_worse = False
        for r in range(n):
            if worse[r]:
                b = tg[r]
                phi[r] = merit(trial[r:r + 1], aM[b:b + 1], f[b:b + 1], lo[b:b + 1], base[b:b + 1], gp, prob)[0]
                worse[r] = phi[r] > phi0[r] + 1e-12 * np.abs(phi0[r])
                any_worse = any_worse or worse[r]
    for r in range(n):
        b = tg[r]
        for q in range(nx):
            x[b, q] = trial[r, q]
        phi_at[b] = phi[r]
        full[b] = alpha[r] == 1.0


@njit(cache=True)
def soft_violation(x, A, lo, soft0, nx):
    """Violation of the soft rows ``soft0..`` of ``A`` (B, ng, nx) at ``x`` (B, nx) given DAQP's lower bounds
    ``lo`` (B, nx + ng): the slacks of the CasADi formulation; ``(sum, max)`` per rollout."""
    B, ng = x.shape[0], A.shape[1]
    shared = A.shape[0] == 1          # one constraint matrix for every rollout
    total, worst = np.zeros(B), np.zeros(B)
    for b in range(B):
        ab = 0 if shared else b
        for r in range(soft0, ng):
            v = lo[b, nx + r]
            for q in range(nx):
                v -= A[ab, r, q] * x[b, q]
            if v > 0.0:
                total[b] += v
                if v > worst[b]:
                    worst[b] = v
    return total, worst


@njit(cache=True)
def merit(X, aM, f, lo, base, gp, prob):
    """The exact-penalty objective of the GP-MPC step at the points ``X`` (n, nx) of n rollouts.

    ``0.5 x^T H x + f^T x`` plus ``l1 s + l2 s^2`` for every violated soft row: the AV gaps (linear,
    ``lo - Ax x`` with DAQP's lower bounds ``lo`` (n, nx + ng)) and the HV gaps with the GP mean at ``x``
    (``-c_i(x)``, ``base`` (n, N)).  This is the objective of the CasADi formulation with its slacks at
    their optimum, so it is what the SQP line search decreases.  ``gp``, ``prob``: a
    :data:`~pipeline.mpc.sqp.records.GPRows` and a :data:`~pipeline.mpc.sqp.records.QPData`.
    """
    Zs, w, c, RaX, Ax_hv, T, gw = gp
    H, Ax, soft0, hv0, l1, l2 = prob.H, prob.Ax, prob.soft0, prob.hv0, prob.l1, prob.l2
    n, nx = X.shape
    N = base.shape[1]
    out = np.empty(n)
    k = np.empty(Zs.shape[0])
    tmp = np.empty(6)
    for b in range(n):
        v = 0.0
        for p in range(nx):
            hx = 0.0
            for q in range(nx):
                hx += H[p, q] * X[b, q]
            v += X[b, p] * (0.5 * hx + f[b, p])
        for r in range(soft0, hv0):
            s = lo[b, nx + r]
            for q in range(nx):
                s -= Ax[r, q] * X[b, q]
            if s > 0.0:
                v += l1 * s + l2 * s * s
        cum = 0.0
        for j in range(N):
            a0 = aM[b, 2 * j]
            a1 = aM[b, 2 * j + 1]
            for q in range(nx):
                a0 += X[b, q] * RaX[q, 2 * j]
                a1 += X[b, q] * RaX[q, 2 * j + 1]
            se_point(a0, a1, Zs, w, k, tmp)
            cum += gw[j] * (c + tmp[0])
            ci = base[b, j] - T * cum
            for q in range(nx):
                ci += Ax_hv[j, q] * X[b, q]
            if ci < 0.0:
                v += -l1 * ci + l2 * ci * ci
        out[b] = v
    return out
