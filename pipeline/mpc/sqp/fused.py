"""A controller step in one compiled call: DAQP through :mod:`pipeline.mpc.daqp_c`, the GP-MPC's SQP around it.

:meth:`pipeline.mpc.qp.QPController.solve` hands a step to :func:`plain_fused` (nominal, CSM) or
:func:`gp_fused` (GP-MPC), which make the calls of its ``daqp.Model`` path in the same order:

* the prediction's start and the step's QP data (:func:`step_terms`);
* :func:`plain_step`: the nominal and CSM controllers, one QP per rollout;
* for the GP-MPC the first linearisation (:func:`gp_first`), a correlated chance constraint's margins
  (:func:`conditioned_bounds`), then :func:`gp_advance`: each rollout's first QP and its SQP iterations
  (the algorithm of :meth:`pipeline.mpc.qp.QPController._iterate`: :func:`~pipeline.mpc.sqp.iteration.sqp_prepare`,
  a QP, :func:`~pipeline.mpc.sqp.merit.line_search`), rollout by rollout.  A rollout's numbers never
  depend on the other rollouts', so solving them one after the other gives the lockstep loop's numbers;
* the step's outputs (:func:`step_tail`).

Rollout state, arrays indexed by rollout: ``stage`` 0 (first QP to solve), 1 (iterating), 3 (finished);
``ok`` every QP succeeded; ``done`` the step is solved.
"""

import numpy as np
from numba import njit

from pipeline.mpc.chance import margin_loop
from pipeline.mpc.daqp_c import CBLAS_COL_MAJOR, CBLAS_TRANS, cblas_dgemv, qp
from pipeline.mpc.sqp.iteration import sqp_prepare
from pipeline.mpc.sqp.linearise import first_qp, measured_deviation, rows_times
from pipeline.mpc.sqp.merit import line_search, soft_violation
from pipeline.mpc.observer import arx_recursion, prepare_vectors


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
               lin_hess, curved, full, phi_at, gp, prob, max_iter, tol, tol_r, halvings):
    """Advance each rollout of ``rollouts`` until it is finished (module doc).

    ``gp`` = ``(Zs, w, c, RaX, Ax_hv, T, gw)`` (the GP in lengthscale units and the HV rows, as in
    :mod:`pipeline.mpc.sqp.linearise`); ``prob`` = ``(H, Ax, sense, hv0, soft0, l1, l2)``.  ``A``, ``lo``
    hold the first QP's linearised HV rows and bounds and ``lin_*`` its linearisation point; they are
    rewritten as the SQP goes.
    """
    Zs, w, c, RaX, Ax_hv, T, gw = gp
    H, Ax, sense, hv0, soft0, l1, l2, floor = prob
    nx = x.shape[1]
    hvb0 = nx + hv0
    lams, xs = ws[9], ws[8]
    one = np.empty(1, dtype=np.int64)
    fb = np.empty(nx)
    Cx = np.empty(nx)
    xq = np.empty((1, nx))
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
        while stage[b] == 1:
            solved, go, kind, W, C = sqp_prepare(one, x, aM, Zs, w, c, RaX, Ax_hv, T, gw, A, hv0, lo, base, mu,
                                                 lin_ax, lin_grad, lin_hess, curved, full, iters, max_iter, tol,
                                                 tol_r, H, nx, floor)
            if solved[0]:
                done[b] = True
            if not go[0]:
                stage[b] = 3
                break
            if kind[0] == 0:                # no curvature: the problem's Hessian
                flag = qp(ws, b, f[b], A[b], True, hi[b], lo[b], H, False, H, sense)
            else:
                _matvec(C[0], x[b], Cx)
                for q in range(nx):
                    fb[q] = f[b, q] - Cx[q]
                flag = qp(ws, b, fb, A[b], True, hi[b], lo[b], W[0], True, H, sense)
            status[b] = flag
            xq[0, :] = xs[b]
            iters[b] += 1
            if flag <= 0:
                ok[b] = False
            _multipliers(lams[b], hvb0, mu[b])
            line_search(one, x, xq, phi_at, full, f, lo, base, aM, H, Ax, Zs, w, c, RaX, Ax_hv, T, gw, soft0, hv0, l1,
                        l2, halvings)
            stage[b] = 1 if ok[b] else 3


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
    ``prev`` has no rows): :func:`~pipeline.mpc.sqp.linearise.first_qp`'s outputs after the plan's GP inputs ``ax``."""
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
    violation (:func:`~pipeline.mpc.sqp.merit.soft_violation`), ``~ok`` and the first stage's margin per rollout."""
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


# -- a whole controller step in one compiled call ------------------------------------------------------------
# QPController.solve's compiled path: the calls above in the order solve makes them, with the arrays that
# outlive the step passed in (numba returns a new array slowly: a few microseconds each, more than the work
# of most of these calls).  Each piece is the function the daqp.Model path calls, so the numbers are the same.

def resolved(dispatcher, args):
    """The compiled overload of the numba ``dispatcher`` for the types of ``args`` (compiled or loaded from the cache
    when missing), to call directly: a call through the dispatcher first types every argument and tuple member to
    pick the overload, most of a :func:`gp_fused` call's argument handling (102 of them).  The caller
    keeps the arguments' types fixed (:meth:`pipeline.mpc.qp.QPController.reset` resolves it again)."""
    sig = tuple(dispatcher.typeof_pyval(a) for a in args)
    if sig not in dispatcher.overloads:
        dispatcher.compile(sig)
    return dispatcher.get_overload(sig)


@njit(cache=True)
def _front(mv, vec, measured, pre, terms, bufs):
    """The prediction's start (``PredictionStart.prepare``'s numbers, :func:`pipeline.mpc.observer.prepare_vectors`)
    into ``vec`` and ``measured`` (the spacing history and observer states updated in place), then :func:`step_terms`
    into ``bufs``' five arrays."""
    n_av, e, states, c, bb, s, g0, h, spacing, observer = pre
    if spacing or observer:
        out, meas, e_new, new_states = prepare_vectors(mv, n_av, e, states, c, bb, s, g0, h, spacing, observer)
        vec[:, :] = out
        if observer:
            measured[:, :] = meas
            states[:, :] = new_states
        if spacing:
            e[:, :] = e_new
    WmR, nx, nfo, lo0, hi0 = terms
    f, offs, aM, lo, hi = step_terms(vec, WmR, nx, nfo, lo0, hi0)
    bufs[0][:, :] = f
    bufs[1][:, :] = offs
    bufs[2][:, :] = aM
    bufs[3][:, :] = lo
    bufs[4][:, :] = hi


@njit(cache=True)
def _tail_into(x, A, lo, soft0, nx, first, ok, margin, outs):
    acc, slack_sum, slack_max, fallback, margin_1 = step_tail(x, A, lo, soft0, nx, first, ok, margin)
    outs[0][:, :] = acc
    outs[1][:] = slack_sum
    outs[2][:] = slack_max
    outs[3][:] = fallback
    outs[4][:] = margin_1


@njit(cache=True)
def plain_fused(ws, mv, vec, measured, pre, terms, bufs, H, Ax, A3, sense, soft0, first, margin, x, status, ok, outs):
    """A nominal or CSM step: the prediction's start, :func:`step_terms`, :func:`plain_step`, :func:`step_tail`; the
    number of rollouts whose QP failed."""
    _front(mv, vec, measured, pre, terms, bufs)
    f, lo, hi = bufs[0], bufs[3], bufs[4]
    plain_step(ws, f, hi, lo, H, Ax, sense, x, status)
    bad = 0
    for b in range(x.shape[0]):
        ok[b] = status[b] > 0
        bad += not ok[b]
    _tail_into(x, A3, lo, soft0, x.shape[1], first, ok, margin, outs)
    return bad


@njit(cache=True)
def gp_fused(ws, state, mv, vec, measured, pre, terms, bufs, gbufs, prev, fst, gp, prob, corr, first, x, status,
             iters, okv, outs, max_iter, tol, tol_r, halvings):
    """A GP-MPC step (``QPController._solve_gp`` and ``_advance`` in one call): the prediction's start,
    :func:`step_terms`, :func:`gp_first`, for a correlated chance constraint the measured deviation, the
    margins (:func:`pipeline.mpc.chance.margin_loop`) and :func:`conditioned_bounds`, then :func:`gp_advance`
    and :func:`step_tail`; the number of rollouts not solved.

    ``gbufs`` = ``(A, var_d, margin, base, shift, z_now)`` receive the step's rows and chance-constraint
    terms; ``corr`` = ``(correlated, measured_z, arx_start, ls, noise, C, rho_j, first, tail, rho_N,
    one_minus_rho, vh0, e0, spacing)`` (``measured_z`` is also the margins' ``conditional``; their ``z_p`` and
    ``dd`` are ``fst``'s).
    """
    _front(mv, vec, measured, pre, terms, bufs)
    f, offs, aM, lo, hi = bufs
    A, var_b, margin_b, base_b, shift_b, z_b = gbufs
    Zs, w, c, RaX, Ax_hv, T, gw = gp
    H, Ax, sense, hv0, soft0, l1, l2, floor = prob
    shift_idx, A2, prior, zq, dd0, std = fst
    nx = x.shape[1]
    ax, grad, hess, var_d, margin, base = gp_first(prev, shift_idx, RaX, aM, offs, Zs, w, c, A2, prior, Ax_hv, T, gw,
                                                   zq, dd0, std, A, lo, hv0, nx)
    (correlated, measured_z, arx_start, ls, noise, C, rho_j, first_stage, tail, rho_N, one_minus_rho, vh0, e0,
     spacing) = corr
    B = x.shape[0]
    if correlated:
        z = np.zeros(B)
        if measured_z:
            model = np.empty(B)
            for b in range(B):
                if arx_start:
                    model[b] = vec[b, vh0]
                else:
                    vh = (vec[b, vh0 + 1], vec[b, vh0 + 2], vec[b, vh0 + 3], vec[b, vh0 + 4])
                    vl = (vec[b, vh0 + 5], vec[b, vh0 + 6], vec[b, vh0 + 7], vec[b, vh0 + 8])
                    if spacing:
                        ep = (vec[b, e0 + 1], vec[b, e0 + 2], vec[b, e0 + 3], vec[b, e0 + 4])
                        model[b] = arx_recursion(pre[3], pre[4], vh, vl, pre[5], ep)
                    else:
                        model[b] = arx_recursion(pre[3], pre[4], vh, vl)
            z = measured_deviation(np.ascontiguousarray(measured[:, 0]), model,
                                   np.ascontiguousarray(vec[:, vh0 + 1]), np.ascontiguousarray(vec[:, vh0 + 5]), ls,
                                   Zs, w, c, A2, prior, noise)
            z_b[:] = z
        margin, shift = margin_loop(var_d, noise, T, C, rho_j, first_stage, measured_z, z, dd0, zq, tail, rho_N,
                                    one_minus_rho)
        base = conditioned_bounds(lo, base, offs, margin, shift, nx + hv0)
        shift_b[:, :] = shift
    var_b[:, :] = var_d
    margin_b[:, :] = margin
    base_b[:, :] = base
    stage, ok, done, mu, curved, full, phi_at, rollouts = state
    stage[:] = 0
    gp_advance(ws, rollouts, stage, x, status, iters, ok, done, mu, f, A, hi, lo, base, aM, ax, grad, hess, curved,
               full, phi_at, gp, prob, max_iter, tol, tol_r, halvings)
    bad = 0
    for b in range(B):
        okv[b] = (ok[b] and done[b]) if max_iter > 1 else ok[b]
        bad += not okv[b]
    _tail_into(x, A, lo, soft0, nx, first, okv, margin, outs)
    return bad
