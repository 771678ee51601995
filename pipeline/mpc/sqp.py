"""A controller step's QPs in one compiled call: DAQP through :mod:`pipeline.mpc.daqp_c`, the GP-MPC's SQP around it.

:meth:`pipeline.mpc.qp.QPController.solve` computes the QP data of every rollout (the linear terms,
the bounds, the GP-MPC's first linearisation) and then hands the QPs to this module:

* :func:`plain_step`: the nominal and CSM controllers, one QP per rollout;
* :func:`gp_advance`: the GP-MPC, each rollout's first QP and then its SQP iterations (the algorithm of
  :meth:`pipeline.mpc.qp.QPController._iterate`: :func:`~pipeline.mpc.linearise.sqp_prepare`, a QP,
  :func:`~pipeline.mpc.linearise.line_search`), rollout by rollout.  A rollout's numbers never depend
  on the other rollouts', so solving them one after the other gives the lockstep loop's numbers.

An iteration whose Lagrangian Hessian is not positive definite needs its eigenvalues clipped
(``QPController._clipped``, numpy's ``eigh``); compiled code would not give numpy's last bits there,
so :func:`gp_advance` parks such a rollout (``stage`` 2, the Hessian in ``Wp``), the caller clips it in
Python and calls again with the parked rollouts, which go on from that QP.

Rollout state, arrays indexed by rollout: ``stage`` 0 (first QP to solve), 1 (iterating), 2 (parked
for a clipped Hessian), 3 (finished); ``ok`` every QP succeeded; ``done`` the step is solved.
"""

import numpy as np
from numba import njit

from pipeline.mpc.daqp_c import CBLAS_COL_MAJOR, CBLAS_TRANS, cblas_dgemv, qp
from pipeline.mpc.linearise import first_qp, line_search, rows_times, soft_violation, sqp_prepare


@njit(cache=True)
def plain_step(ws, f, hi, lo, H, Ax, sense, x, status):
    """One QP per rollout with the problem's ``H`` and ``Ax``: ``x`` (B, nx) and ``status`` (B,) filled."""
    for b in range(f.shape[0]):
        status[b] = qp(ws, b, f[b], Ax, False, hi[b], lo[b], H, False, H, sense)
        x[b, :] = ws[8][b]


@njit(cache=True)
def _matvec(C, v, out):
    """``out = C @ v`` by the OpenBLAS ``dgemv`` that numpy's ``@`` calls for a C-ordered (n, n) matrix."""
    n = C.shape[0]
    cblas_dgemv(CBLAS_COL_MAJOR, CBLAS_TRANS, n, n, 1.0, C.ctypes.data, n, v.ctypes.data, 1, 0.0, out.ctypes.data, 1)


@njit(cache=True)
def _multipliers(lam, hvb0, mu):
    """The HV rows' multipliers ``mu = np.maximum(-lam[hvb], 0.0)``, numpy's rule to the sign of a zero."""
    for i in range(mu.shape[0]):
        v = -lam[hvb0 + i]
        mu[i] = v if (v >= 0.0 or np.isnan(v)) else 0.0


@njit(cache=True)
def gp_advance(ws, rollouts, stage, x, status, iters, ok, done, mu, f, A, hi, lo, base, aM, lin_ax, lin_grad,
               lin_hess, curved, full, phi_at, Wp, gp, prob, max_iter, tol, tol_r, halvings):
    """Advance each rollout of ``rollouts`` until it is finished or parked (module doc).

    ``gp`` = ``(Zs, w, c, RaX, Ax_hv, T, gw)`` (the GP in lengthscale units and the HV rows, as in
    :mod:`pipeline.mpc.linearise`); ``prob`` = ``(H, Ax, sense, hv0, soft0, l1, l2)``.  ``A``, ``lo``
    hold the first QP's linearised HV rows and bounds and ``lin_*`` its linearisation point; they are
    rewritten as the SQP goes.  A parked rollout's ``Wp[b]`` must be clipped before the next call.
    Returns the number of rollouts parked.
    """
    Zs, w, c, RaX, Ax_hv, T, gw = gp
    H, Ax, sense, hv0, soft0, l1, l2 = prob
    nx = x.shape[1]
    hvb0 = nx + hv0
    lams, xs = ws[9], ws[8]
    one = np.empty(1, dtype=np.int64)
    fb = np.empty(nx)
    Cx = np.empty(nx)
    xq = np.empty((1, nx))
    parked = 0
    for b in rollouts:
        one[0] = b
        if stage[b] == 0:
            full[b], phi_at[b], curved[b], done[b] = True, np.nan, False, False
            status[b] = qp(ws, b, f[b], A[b], True, hi[b], lo[b], H, False, H, sense)
            x[b, :] = xs[b]
            ok[b] = status[b] > 0
            _multipliers(lams[b], hvb0, mu[b])
            if max_iter <= 1 or not ok[b]:
                stage[b] = 3
                continue
            stage[b] = 1
        while stage[b] == 1 or stage[b] == 2:
            if stage[b] == 1:
                solved, go, kind, W, C = sqp_prepare(one, x, aM, Zs, w, c, RaX, Ax_hv, T, gw, A, hv0, lo, base, mu,
                                                     lin_ax, lin_grad, lin_hess, curved, full, iters, max_iter, tol,
                                                     tol_r, H, nx)
                if solved[0]:
                    done[b] = True
                if not go[0]:
                    stage[b] = 3
                    break
                if kind[0] == 2:            # not positive definite: the caller clips its eigenvalues
                    Wp[b, :, :] = W[0]
                    stage[b] = 2
                    parked += 1
                    break
                k, Wb, Cb = kind[0], W[0], C[0]
            else:                           # parked, now clipped
                k, Wb = 2, Wp[b]
                Cb = Wb - H
            if k == 0:                      # no curvature: the problem's Hessian
                flag = qp(ws, b, f[b], A[b], True, hi[b], lo[b], H, False, H, sense)
            else:
                _matvec(Cb, x[b], Cx)
                for q in range(nx):
                    fb[q] = f[b, q] - Cx[q]
                flag = qp(ws, b, fb, A[b], True, hi[b], lo[b], Wb, True, H, sense)
            status[b] = flag
            xq[0, :] = xs[b]
            iters[b] += 1
            if flag <= 0:
                ok[b] = False
            _multipliers(lams[b], hvb0, mu[b])
            line_search(one, x, xq, phi_at, full, f, lo, base, aM, H, Ax, Zs, w, c, RaX, Ax_hv, T, gw, soft0, hv0, l1,
                        l2, halvings)
            stage[b] = 1 if ok[b] else 3
    return parked


@njit(cache=True)
def step_terms(mv, WmR, nx, nfo, lo0, hi0):
    """The QP data that depend on the measurements ``mv`` (B, nm): ``f`` (B, nx), the bounds' offsets (B, nx + ng),
    the GP inputs' measurement terms ``aM`` and DAQP's bounds ``lo``, ``hi`` (``QPController.solve``'s first lines)."""
    fo = rows_times(mv, WmR)
    B, nb = mv.shape[0], nfo - nx
    f, offs = np.empty((B, nx)), np.empty((B, nb))
    aM = np.empty((B, fo.shape[1] - nfo))
    lo, hi = np.empty((B, nb)), np.empty((B, nb))
    for b in range(B):
        for q in range(nx):
            f[b, q] = fo[b, q]
        for q in range(nb):
            o = fo[b, nx + q]
            offs[b, q] = o
            lo[b, q] = lo0[q] - o
            hi[b, q] = hi0[q] - o
        for q in range(aM.shape[1]):
            aM[b, q] = fo[b, nfo + q]
    return f, offs, aM, lo, hi


@njit(cache=True)
def gp_first(prev, shift, RaX, aM, offs, Zs, w, c, A2, prior, Ax_hv, T, gw, z, dd, std, A, lo, hv0, nx):
    """The GP-MPC's first linearisation, at the previous solutions ``prev`` (B, nx) shifted by ``shift`` (zeros when
    ``prev`` has no rows): :func:`~pipeline.mpc.linearise.first_qp`'s outputs after the plan's GP inputs ``ax``."""
    B = aM.shape[0]
    plan = np.zeros((B, nx)) if prev.shape[0] == 0 else prev[:, shift]
    ax = rows_times(plan, RaX)
    grad, hess, var, margin, base = first_qp(ax, aM, offs, Zs, w, c, A2, prior, RaX, Ax_hv, T, gw, z, dd, std, A, lo,
                                             hv0, nx)
    return ax, grad, hess, var, margin, base


@njit(cache=True)
def conditioned_bounds(lo, base, offs, margin, shift, hvb0):
    """The HV rows' bounds of a correlated chance constraint (``QPController._solve_gp``): with ``cb = lo + base``
    (the linearisation's bound terms), the new ``base = offs - margin - shift`` and ``lo = cb - base``, in place
    for ``lo``; returns the new ``base``."""
    B, N = base.shape
    out = np.empty((B, N))
    for b in range(B):
        for j in range(N):
            cb = lo[b, hvb0 + j] + base[b, j]
            nb = offs[b, hvb0 + j] - margin[b, j] - shift[b, j]
            lo[b, hvb0 + j] = cb - nb
            out[b, j] = nb
    return out


@njit(cache=True)
def step_tail(x, A, lo, soft0, nx, first, ok, margin):
    """A step's outputs after its QPs (and any IPOPT fallbacks): the first controls ``x[:, first]``, the soft rows'
    violation (:func:`~pipeline.mpc.linearise.soft_violation`), ``~ok`` and the first stage's margin per rollout."""
    B = x.shape[0]
    slack_sum, slack_max = soft_violation(x, A, lo, soft0, nx)
    acc = np.empty((B, first.shape[0]))
    fallback = np.empty(B, dtype=np.bool_)
    margin_1 = np.empty(B)
    for b in range(B):
        for i in range(first.shape[0]):
            acc[b, i] = x[b, first[i]]
        fallback[b] = not ok[b]
        margin_1[b] = margin[b, 0] if margin.shape[0] == B else margin[0, 0]
    return acc, slack_sum, slack_max, fallback, margin_1
