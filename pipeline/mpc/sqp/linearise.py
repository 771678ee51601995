"""The GP-MPC's QP with eq. (21e) linearised: the HV-gap rows and their bounds at a plan (compiled).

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
def _stages(ax, aM, gp, g, grad, hess, rows, cb, K):
    """GP at every stage of every rollout and the linearised HV rows (see module doc; ``gp`` a
    :data:`~pipeline.mpc.sqp.records.GPRows`); fills the outputs."""
    Zs, w, c, RaX, Ax_hv, T, gw = gp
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
def linearise(ax, aM, gp):
    """GP mean ``g`` (B, N), gradient (B, 2N), Hessian (B, N, 2, 2) at every stage, and the linearised
    HV rows ``rows`` (B, N, nx) with their bound terms ``cb`` (B, N); ``gp`` a :data:`~pipeline.mpc.sqp.records.GPRows`."""
    B, N2 = ax.shape
    N, nx = N2 // 2, gp.RaX.shape[0]
    g, grad, hess = np.empty((B, N)), np.empty((B, N2)), np.empty((B, N, 2, 2))
    rows, cb = np.empty((B, N, nx)), np.empty((B, N))
    _stages(ax, aM, gp, g, grad, hess, rows, cb, np.empty((B * N, gp.Zs.shape[0])))
    return g, grad, hess, rows, cb


@njit(cache=True)
def first_qp(ax, aM, offs, gp, A2, prior, z, dd, std, A, lo, hv0, nx):
    """The first QP of a GP-MPC step, linearised at the shifted plan (inputs ``ax``, ``aM``; ``gp`` a
    :data:`~pipeline.mpc.sqp.records.GPRows`, ``A2`` and ``prior`` the GP's variance terms).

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
    T, gw = gp.T, gp.gw
    B, N2 = ax.shape
    N, m = N2 // 2, gp.Zs.shape[0]
    g, grad, hess = np.empty((B, N)), np.empty((B, N2)), np.empty((B, N, 2, 2))
    rows, cb = np.empty((B, N, nx)), np.empty((B, N))
    K = np.empty((B * N, m))
    _stages(ax, aM, gp, g, grad, hess, rows, cb, K)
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
