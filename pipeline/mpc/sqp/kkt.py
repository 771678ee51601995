"""Does a QP's solution solve the nonlinear step?  The first-order (KKT) test of the GP-MPC's SQP (compiled).

The test of :meth:`pipeline.mpc.qp.QPController._iterate`: at a QP solution, each HV-gap constraint evaluated
with the GP mean itself equals its linearisation (:mod:`pipeline.mpc.sqp.linearise`) to ``tol``, or both hold;
and, with the QP's multipliers, the nonlinear problem's Lagrangian gradient differs from the linearised one's by
at most ``tol_r``.  The QP's solution then satisfies the nonlinear step's first-order conditions.

References
----------
J. Nocedal, S. J. Wright, *Numerical Optimization*, 2nd ed., Springer, 2006, ch. 12 (first-order conditions)
and ch. 18 (sequential quadratic programming).
"""

import numpy as np
from numba import njit

from pipeline.mpc.sqp.linearise import linearise, rows_times


@njit(cache=True)
def solved(x, g, grad, ax, rows_used, lo_used, base, mu, lin, gp, tol, tol_r):
    """Which QP solutions ``x`` (B, nx) solve the nonlinear step (the test of :meth:`QPController._iterate`).

    ``g``, ``grad`` at the solutions; ``rows_used``, ``lo_used`` the HV rows the QP enforced, linearised at
    ``lin`` (a :data:`~pipeline.mpc.sqp.records.Linearisation`: its Hessian counts where ``curved``, the QP's
    Hessian had the curvature); ``mu`` (B, N) the QP's HV multipliers; ``gp`` a
    :data:`~pipeline.mpc.sqp.records.GPRows`.
    """
    lin_ax, lin_grad, lin_hess, curved = lin
    RaX, Ax_hv, T = gp.RaX, gp.Ax_hv, gp.T
    B, N = g.shape
    nx = x.shape[1]
    out = np.zeros(B, dtype=np.bool_)
    r = np.empty(nx)
    for b in range(B):
        ok = True
        cum = 0.0
        any_mu = False
        for i in range(N):
            cum += g[b, i]
            c_true = base[b, i] - T * cum
            c_lin = -lo_used[b, i]
            for q in range(nx):
                c_true += Ax_hv[i, q] * x[b, q]
                c_lin += rows_used[b, i, q] * x[b, q]
            if not (abs(c_true - c_lin) <= tol or (c_lin >= -tol and c_true >= -tol)):
                ok = False
            if mu[b, i] > 0.0:
                any_mu = True
        if ok and any_mu:       # stationarity of the Lagrangian with the QP's multipliers
            r[:] = 0.0
            kappa = 0.0
            for j in range(N - 1, -1, -1):
                kappa += mu[b, j]                     # stage j's term is in every row i >= j
                e0 = grad[b, 2 * j] - lin_grad[b, 2 * j]
                e1 = grad[b, 2 * j + 1] - lin_grad[b, 2 * j + 1]
                if curved[b]:
                    da0 = ax[b, 2 * j] - lin_ax[b, 2 * j]
                    da1 = ax[b, 2 * j + 1] - lin_ax[b, 2 * j + 1]
                    e0 -= lin_hess[b, j, 0, 0] * da0 + lin_hess[b, j, 0, 1] * da1
                    e1 -= lin_hess[b, j, 1, 0] * da0 + lin_hess[b, j, 1, 1] * da1
                for q in range(nx):
                    r[q] += T * kappa * (e0 * RaX[q, 2 * j] + e1 * RaX[q, 2 * j + 1])
            for q in range(nx):
                if abs(r[q]) > tol_r:
                    ok = False
        out[b] = ok
    return out


@njit(cache=True)
def check(x, aM, gp, A, hv0, lo, base, mu, lin, tol, tol_r, nx):
    """:func:`linearise` at the QP solutions ``x`` and :func:`solved` there, in one call (the SQP's test after each QP).

    ``A`` (B, ng, nx) and ``lo`` (B, nx + ng) are the QP's rows and DAQP's lower bounds, the HV rows from ``hv0``.
    Returns ``(done, ax, g, grad, hess, rows, cb)``."""
    N = gp.Ax_hv.shape[0]
    ax = rows_times(x, gp.RaX)
    g, grad, hess, rows, cb = linearise(ax, aM, gp)
    done = solved(x, g, grad, ax, A[:, hv0:hv0 + N], lo[:, nx + hv0:nx + hv0 + N], base, mu, lin, gp, tol, tol_r)
    return done, ax, g, grad, hess, rows, cb
