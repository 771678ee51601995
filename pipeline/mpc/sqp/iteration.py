"""One SQP iteration of the GP-MPC up to its QPs, for a batch of rollouts (compiled).

The KKT test (:mod:`pipeline.mpc.sqp.kkt`) at the last QP's solution; where the step is not solved, the
linearisation again (:mod:`pipeline.mpc.sqp.linearise`) and the Lagrangian's Hessian, convexified where it is
not positive definite (:mod:`pipeline.mpc.sqp.convexify`).  The QPs and the line search
(:mod:`pipeline.mpc.sqp.merit`) follow in :mod:`pipeline.mpc.sqp.fused` or :class:`pipeline.mpc.qp.QPController`.
"""

import numpy as np
from numba import njit

from pipeline.mpc.sqp.convexify import convex_curvature, convexified, curvature, positive_definite
from pipeline.mpc.sqp.kkt import check
from pipeline.mpc.sqp.records import Linearisation


@njit(cache=True)
def sqp_prepare(todo, x, aM, gp, prob, A, lo, base, mu, lin, full, iters, max_iter, tol, tol_r, nx):
    """One SQP iteration up to its QPs, for the rollouts ``todo`` (:meth:`pipeline.mpc.qp.QPController._iterate`).

    For each rollout ``b`` of ``todo``: :func:`check` at its QP's solution ``x[b]`` (with ``full[b]``: the last
    step was the QP's own solution); when that does not solve the step and ``iters[b] < max_iter``, the mean is
    linearised there again: the HV rows of ``A[b]`` and their bounds in ``lo[b]`` are rewritten, the linearisation
    point goes into row ``b`` of ``lin`` (a :data:`~pipeline.mpc.sqp.records.Linearisation`), and the Lagrangian's
    Hessian ``W = H + C`` (:func:`curvature` weighted by ``mu[b]``; ``H`` the QP's, of ``prob``, a
    :data:`~pipeline.mpc.sqp.records.QPData`) is tested for positive definiteness; where it is not, ``W`` is its
    :func:`convexified` stand-in (``prob.floor``: its least eigenvalue).  ``gp``: a
    :data:`~pipeline.mpc.sqp.records.GPRows`.  Each rollout's arithmetic is the one of
    :func:`check` and :func:`curvature` on that rollout alone.

    Returns
    -------
    done, go : (n,) bool
        The step is solved; the rollout takes another QP.
    kind : (n,) int
        For a rollout that goes on: 0 its curvature is zero (the QP keeps ``H``), 1 ``H + C`` is positive
        definite, 2 it is not (``W`` is :func:`convexified`'s).
    W, C : (n, nx, nx)
        The QP's Hessian and, for kinds 1 and 2, ``W - H`` (the curvature the QP's linear term corrects for).
    """
    RaX, T, N = gp.RaX, gp.T, gp.Ax_hv.shape[0]
    H, hv0, floor = prob.H, prob.hv0, prob.floor
    lin_ax, lin_grad, lin_hess, curved = lin
    n = todo.shape[0]
    done = np.zeros(n, dtype=np.bool_)
    go = np.zeros(n, dtype=np.bool_)
    kind = np.zeros(n, dtype=np.int64)
    W = np.zeros((n, nx, nx))
    Cw = np.zeros((n, nx, nx))
    for r in range(n):
        b = todo[r]
        one = Linearisation(lin_ax[b:b + 1], lin_grad[b:b + 1], lin_hess[b:b + 1], curved[b:b + 1])
        ok, ax, g, grad, hess, rows, cb = check(x[b:b + 1], aM[b:b + 1], gp, A[b:b + 1], hv0, lo[b:b + 1],
                                                base[b:b + 1], mu[b:b + 1], one, tol, tol_r, nx)
        done[r] = ok[0] and full[b]
        if done[r] or iters[b] >= max_iter:
            continue
        go[r] = True
        C = curvature(hess, mu[b:b + 1], RaX, T)[0]
        for i in range(N):
            for q in range(nx):
                A[b, hv0 + i, q] = rows[0, i, q]
            lo[b, nx + hv0 + i] = cb[0, i] - base[b, i]
        nonzero = False
        for p in range(nx):
            for q in range(nx):
                if C[p, q] != 0.0:
                    nonzero = True
        for q in range(ax.shape[1]):
            lin_ax[b, q] = ax[0, q]
            lin_grad[b, q] = grad[0, q]
        for j in range(N):
            for u in range(2):
                for v in range(2):
                    lin_hess[b, j, u, v] = hess[0, j, u, v]
        curved[b] = nonzero
        if not nonzero:
            continue
        for p in range(nx):
            for q in range(nx):
                W[r, p, q] = H[p, q] + C[p, q]
        if positive_definite(W[r]):
            kind[r] = 1
        else:               # not positive definite: as much of C as keeps the eigenvalues at the floor
            kind[r] = 2
            convexified(H, C, convex_curvature(hess, mu[b:b + 1], RaX, T)[0], floor, W[r])
        for p in range(nx):
            for q in range(nx):
                Cw[r, p, q] = W[r, p, q] - H[p, q]
    return done, go, kind, W, Cw
