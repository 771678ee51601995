"""Compiled pieces of the GP-MPC's QP (eq. 21e linearised): the HV-gap rows, the KKT test, the curvature.

Notation of :mod:`pipeline.mpc.qp`: per rollout ``b``, stage ``j = 0..N-1`` has the GP
input ``a'_j = ax[2j:2j+2] + aM[2j:2j+2]`` (lengthscale units) with ``ax = x @ RaX``;
HV-gap row ``i`` (stage ``i + 1``) reads

    c_i(x) = Ax_hv[i] x + base[i] - T sum_{j <= i} mu(a'_j(x)) >= 0,

and its linearisation at a plan ``x_bar`` is ``rows[i] x - lo[i] >= 0`` with
``rows[i] = Ax_hv[i] - T sum_{j <= i} grad_j . RaX_j`` and ``lo[i] = cb[i] - base[i]``,
``cb[i] = T sum_{j <= i} (mu_j - grad_j . ax_j)``.  Stage ``j``'s GP term is weighted by
``gw[j]`` (0 for the first stage when the prediction starts from the measured HV velocity,
which already holds that correction; 1 otherwise).  Loops, not numpy calls: each call handles
a whole batch for the price of one.
"""

import numpy as np
from numba import njit

from pipeline.gp.kernels import se_gp, se_point


@njit(cache=True)
def _stages(ax, aM, Zs, w, c, RaX, Ax_hv, T, gw, g, grad, hess, rows, cb, K):
    """GP at every stage of every rollout and the linearised HV rows (see module doc); fills the outputs."""
    B, N2 = ax.shape
    N, nx = N2 // 2, RaX.shape[0]
    out = np.empty(6)
    cum = np.empty(nx)
    for b in range(B):
        cum[:] = 0.0
        cc = 0.0
        for j in range(N):
            a0 = ax[b, 2 * j] + aM[b, 2 * j]
            a1 = ax[b, 2 * j + 1] + aM[b, 2 * j + 1]
            se_point(a0, a1, Zs, w, K[b * N + j], out)
            wj = gw[j]
            gj, d0, d1 = wj * (c + out[0]), wj * out[1], wj * out[2]
            g[b, j], grad[b, 2 * j], grad[b, 2 * j + 1] = gj, d0, d1
            hess[b, j, 0, 0], hess[b, j, 0, 1] = wj * out[3], wj * out[4]
            hess[b, j, 1, 0], hess[b, j, 1, 1] = wj * out[4], wj * out[5]
            for q in range(nx):
                cum[q] += T * (d0 * RaX[q, 2 * j] + d1 * RaX[q, 2 * j + 1])
                rows[b, j, q] = Ax_hv[j, q] - cum[q]
            cc += T * (gj - d0 * ax[b, 2 * j] - d1 * ax[b, 2 * j + 1])
            cb[b, j] = cc


@njit(cache=True)
def linearise(ax, aM, Zs, w, c, RaX, Ax_hv, T, gw):
    """GP mean ``g`` (B, N), gradient (B, 2N), Hessian (B, N, 2, 2) at every stage, and the linearised
    HV rows ``rows`` (B, N, nx) with their bound terms ``cb`` (B, N)."""
    B, N2 = ax.shape
    N, nx = N2 // 2, RaX.shape[0]
    g, grad, hess = np.empty((B, N)), np.empty((B, N2)), np.empty((B, N, 2, 2))
    rows, cb = np.empty((B, N, nx)), np.empty((B, N))
    _stages(ax, aM, Zs, w, c, RaX, Ax_hv, T, gw, g, grad, hess, rows, cb, np.empty((B * N, Zs.shape[0])))
    return g, grad, hess, rows, cb


@njit(cache=True)
def first_qp(ax, aM, offs, Zs, w, c, A2, prior, RaX, Ax_hv, T, gw, z, dd, std, A, lo, hv0, nx):
    """The first QP of a GP-MPC step, linearised at the shifted plan (inputs ``ax``, ``aM``).

    Writes the HV rows into ``A`` (B, ng, nx; rows ``hv0..hv0+N``) and their lower bounds into ``lo``
    (B, nx + ng); the margin (21h) is ``dd + z sqrt(T^2 sum_{j<=i} Sigma^d_j + 1e-12)`` with the latent
    variance ``Sigma^d`` at the plan (``offs`` are the bounds' measurement offsets, ``dd = delta + delta_ext``);
    with ``std`` the sum is of ``sqrt(Sigma^d_j + 1e-12)``, the published code's tightening.

    Returns
    -------
    grad, hess : (B, 2N), (B, N, 2, 2)
    var : (B, N)
        ``Sigma^d`` along the plan.
    margin, base : (B, N)
        The margin and ``base = offs_hv - margin`` of ``c_i(x) = Ax_hv x + base - T sum mu >= 0``.
    """
    B, N2 = ax.shape
    N, m = N2 // 2, Zs.shape[0]
    g, grad, hess = np.empty((B, N)), np.empty((B, N2)), np.empty((B, N, 2, 2))
    rows, cb = np.empty((B, N, nx)), np.empty((B, N))
    K = np.empty((B * N, m))
    _stages(ax, aM, Zs, w, c, RaX, Ax_hv, T, gw, g, grad, hess, rows, cb, K)
    var, margin, base = np.empty((B, N)), np.empty((B, N)), np.empty((B, N))
    lob0 = nx + hv0
    for b in range(B):
        Kb = K[b * N:(b + 1) * N]
        KA = np.dot(Kb, A2)             # one rollout at a time: the same BLAS call whatever B is
        acc = 0.0
        for j in range(N):
            q = 0.0
            for i in range(m):
                q += KA[j, i] * Kb[j, i]
            v = prior - q
            v = v if v > 0.0 else 0.0
            var[b, j] = v
            acc += T * T * gw[j] * (np.sqrt(v + 1e-12) if std else v)
            mg = dd + z * np.sqrt(acc + 1e-12)
            margin[b, j] = mg
            base[b, j] = offs[b, lob0 + j] - mg
            lo[b, lob0 + j] = cb[b, j] - base[b, j]
            for q2 in range(nx):
                A[b, hv0 + j, q2] = rows[b, j, q2]
    return grad, hess, var, margin, base


@njit(cache=True)
def solved(x, g, grad, ax, rows_used, lo_used, base, Ax_hv, mu, lin_ax, lin_grad, lin_hess, curved, RaX, T, tol, tol_r):
    """Which QP solutions ``x`` (B, nx) solve the nonlinear step (the test of :meth:`QPController._iterate`).

    ``g``, ``grad`` at the solutions; ``rows_used``, ``lo_used`` the HV rows the QP enforced, linearised at
    ``lin_ax`` with gradient ``lin_grad`` (and Hessian ``lin_hess`` where ``curved``: the QP's Hessian had
    the curvature); ``mu`` (B, N) the QP's HV multipliers.
    """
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
def check(x, aM, Zs, w, c, RaX, Ax_hv, T, gw, A, hv0, lo, base, mu, lin_ax, lin_grad, lin_hess, curved, tol, tol_r, nx):
    """:func:`linearise` at the QP solutions ``x`` and :func:`solved` there, in one call (the SQP's test after each QP).

    ``A`` (B, ng, nx) and ``lo`` (B, nx + ng) are the QP's rows and DAQP's lower bounds, the HV rows from ``hv0``.
    Returns ``(done, ax, g, grad, hess, rows, cb)``."""
    N = Ax_hv.shape[0]
    ax = rows_times(x, RaX)
    g, grad, hess, rows, cb = linearise(ax, aM, Zs, w, c, RaX, Ax_hv, T, gw)
    done = solved(x, g, grad, ax, A[:, hv0:hv0 + N], lo[:, nx + hv0:nx + hv0 + N], base, Ax_hv, mu, lin_ax, lin_grad,
                  lin_hess, curved, RaX, T, tol, tol_r)
    return done, ax, g, grad, hess, rows, cb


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
def sqp_prepare(todo, x, aM, Zs, w, c, RaX, Ax_hv, T, gw, A, hv0, lo, base, mu, lin_ax, lin_grad, lin_hess, curved, full,
                iters, max_iter, tol, tol_r, H, nx, floor):
    """One SQP iteration up to its QPs, for the rollouts ``todo`` (:meth:`pipeline.mpc.qp.QPController._iterate`).

    For each rollout ``b`` of ``todo``: :func:`check` at its QP's solution ``x[b]`` (with ``full[b]``: the last
    step was the QP's own solution); when that does not solve the step and ``iters[b] < max_iter``, the mean is
    linearised there again: the HV rows of ``A[b]`` and their bounds in ``lo[b]`` are rewritten, the linearisation
    point goes into ``lin_*[b]`` and ``curved[b]``, and the Lagrangian's Hessian ``W = H + C`` (:func:`curvature`
    weighted by ``mu[b]``) is tested for positive definiteness; where it is not, ``W`` is its
    :func:`convexified` stand-in (``floor``: its least eigenvalue).  Each rollout's arithmetic is the one of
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
    n = todo.shape[0]
    N = Ax_hv.shape[0]
    done = np.zeros(n, dtype=np.bool_)
    go = np.zeros(n, dtype=np.bool_)
    kind = np.zeros(n, dtype=np.int64)
    W = np.zeros((n, nx, nx))
    Cw = np.zeros((n, nx, nx))
    for r in range(n):
        b = todo[r]
        ok, ax, g, grad, hess, rows, cb = check(x[b:b + 1], aM[b:b + 1], Zs, w, c, RaX, Ax_hv, T, gw, A[b:b + 1], hv0,
                                                lo[b:b + 1], base[b:b + 1], mu[b:b + 1], lin_ax[b:b + 1],
                                                lin_grad[b:b + 1], lin_hess[b:b + 1], curved[b:b + 1], tol, tol_r, nx)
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


@njit(cache=True)
def line_search(tg, x, xq, phi_at, full, f, lo, base, aM, H, Ax, Zs, w, c, RaX, Ax_hv, T, gw, soft0, hv0, l1, l2,
                halvings):
    """The SQP's step from ``x[b]`` to the QP solutions ``xq`` (n, nx) of the rollouts ``tg``, in place.

    Each step is halved (at most ``halvings`` times) until the exact-penalty objective (:func:`merit`) does
    not increase; ``x[tg]`` becomes the accepted points, ``phi_at[tg]`` the objective there (NaN: not yet
    known, computed) and ``full[tg]`` whether the QP's own solution was taken.  A rollout's step depends only
    on its own data, whatever the other rollouts' line searches do.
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
            phi0[r] = merit(x_old[r:r + 1], aM[b:b + 1], f[b:b + 1], lo[b:b + 1], base[b:b + 1], H, Ax, Zs, w, c,
                            RaX, Ax_hv, T, gw, soft0, hv0, l1, l2)[0]
        else:
            phi0[r] = phi_at[b]
        phi[r] = merit(xq[r:r + 1], aM[b:b + 1], f[b:b + 1], lo[b:b + 1], base[b:b + 1], H, Ax, Zs, w, c, RaX, Ax_hv,
                       T, gw, soft0, hv0, l1, l2)[0]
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
                phi[r] = merit(trial[r:r + 1], aM[b:b + 1], f[b:b + 1], lo[b:b + 1], base[b:b + 1], H, Ax, Zs, w, c,
                               RaX, Ax_hv, T, gw, soft0, hv0, l1, l2)[0]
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
def merit(X, aM, f, lo, base, H, Ax, Zs, w, c, RaX, Ax_hv, T, gw, soft0, hv0, l1, l2):
    """The exact-penalty objective of the GP-MPC step at the points ``X`` (n, nx) of n rollouts.

    ``0.5 x^T H x + f^T x`` plus ``l1 s + l2 s^2`` for every violated soft row: the AV gaps (linear,
    ``lo - Ax x`` with DAQP's lower bounds ``lo`` (n, nx + ng)) and the HV gaps with the GP mean at ``x``
    (``-c_i(x)``, ``base`` (n, N)).  This is the objective of the CasADi formulation with its slacks at
    their optimum, so it is what the SQP line search decreases.
    """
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


@njit(cache=True)
def rows_times(X, W):
    """``X @ W`` computed row by row in a fixed order, so a row's result does not depend on the other rows
    (BLAS picks its kernels by shape, which can change the last bits with the batch size)."""
    n, k = X.shape
    p = W.shape[1]
    out = np.zeros((n, p))
    for b in range(n):
        for i in range(k):
            xi = X[b, i]
            if xi != 0.0:
                for j in range(p):
                    out[b, j] += xi * W[i, j]
    return out


@njit(cache=True)
def measured_deviation(measured, model, vh1, vl0, ls, Zs, w, c, A2, prior, noise):
    """The HV deviation measured at this step, standardised, for ``B`` rollouts (each argument (B,) but ``ls``
    (2,), the GP's lengthscales, and the GP's arrays): ``(measured - model - mu(a)) / max(s, 1e-9)``, the GP
    at ``a = (vh1, vl0)`` (the previous step's input), ``s = sqrt(Sigma^d(a) + noise)``
    (:meth:`pipeline.mpc.qp.QPController._measured_residual`)."""
    B = measured.shape[0]
    a = np.empty((B, 2))
    for b in range(B):
        a[b, 0], a[b, 1] = vh1[b] / ls[0], vl0[b] / ls[1]
    mean, _, _, var = se_gp(a, Zs, w, c, A2, prior, True)
    out = np.empty(B)
    for b in range(B):
        sd = np.sqrt(var[b] + noise)
        out[b] = (measured[b] - model[b] - mean[b]) / (sd if sd > 1e-9 else 1e-9)
    return out
