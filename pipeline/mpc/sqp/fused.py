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

Each rollout's state is a :data:`~pipeline.mpc.sqp.records.Rollouts`; the step's constants, built once per
batch, are one record (:data:`~pipeline.mpc.sqp.records.PlainStep`, :data:`~pipeline.mpc.sqp.records.GPStep`).
"""

import numpy as np
from numba import njit

from pipeline.mpc.chance import margin_loop
from pipeline.mpc.daqp_c import CBLAS_COL_MAJOR, CBLAS_TRANS, cblas_dgemv, qp
from pipeline.mpc.observer import arx_recursion, prepare_vectors
from pipeline.mpc.sqp.iteration import sqp_prepare
from pipeline.mpc.sqp.linearise import first_qp, measured_deviation, rows_times
from pipeline.mpc.sqp.merit import line_search, soft_violation
from pipeline.mpc.sqp.records import Linearisation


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
def gp_advance(ws, step, state, bufs, A, base, lin, x, status, iters):
    """Advance each rollout of ``state.rollouts`` until it is finished (module doc).

    ``step`` the step's :data:`~pipeline.mpc.sqp.records.GPStep`, ``state`` a
    :data:`~pipeline.mpc.sqp.records.Rollouts`, ``bufs`` the step's :data:`~pipeline.mpc.sqp.records.Buffers`,
    ``lin`` a :data:`~pipeline.mpc.sqp.records.Linearisation`.  ``A``, ``bufs.lo`` hold the first QP's linearised HV
    rows and bounds and ``lin`` its linearisation point; they are rewritten as the SQP goes.
    """
    gp, prob, max_iter, tol, tol_r, halvings = step.gp, step.prob, step.max_iter, step.tol, step.tol_r, step.halvings
    f, hi, lo, aM = bufs.f, bufs.hi, bufs.lo, bufs.aM
    stage, ok, done, mu, full, phi_at, rollouts = (state.stage, state.ok, state.done, state.mu, state.full,
                                                   state.phi_at, state.rollouts)
    H, sense, hv0 = prob.H, prob.sense, prob.hv0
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
            full[b], phi_at[b], lin.curved[b], done[b] = True, np.nan, False, False
            status[b] = qp(ws, b, f[b], A[b], True, hi[b], lo[b], H, False, H, sense)
            x[b, :] = xs[b]
            ok[b] = status[b] > 0
            _multipliers(lams[b], hvb0, mu[b])
            if max_iter <= 1 or not ok[b]:
                stage[b] = 3
                continue
            stage[b] = 1
        while stage[b] == 1:
            solved, go, kind, W, C = sqp_prepare(one, x, aM, gp, prob, A, lo, base, mu, lin, full, iters, max_iter,
                                                 tol, tol_r, nx)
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
            line_search(one, x, xq, phi_at, full, f, lo, base, aM, gp, prob, halvings)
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
def gp_first(prev, shift, aM, offs, gp, A2, prior, z, dd, std, A, lo, hv0, nx):
    """The GP-MPC's first linearisation, at the previous solutions ``prev`` (B, nx) shifted by ``shift`` (zeros when
    ``prev`` has no rows): :func:`~pipeline.mpc.sqp.linearise.first_qp`'s outputs after the plan's GP inputs ``ax``
    (``gp`` a :data:`~pipeline.mpc.sqp.records.GPRows`)."""
    B = aM.shape[0]
    plan = np.zeros((B, nx)) if prev.shape[0] == 0 else prev[:, shift]
    ax = rows_times(plan, gp.RaX)
    grad, hess, var, margin, base = first_qp(ax, aM, offs, gp, A2, prior, z, dd, std, A, lo, hv0, nx)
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

@njit(cache=True)
def _front(mv, vec, measured, start, terms, bufs):
    """The prediction's start (``PredictionStart.prepare``'s numbers, :func:`pipeline.mpc.observer.prepare_vectors`)
    into ``vec`` and ``measured`` (the spacing history and observer states of ``start``, a
    :data:`~pipeline.mpc.sqp.records.Start`, updated in place), then :func:`step_terms` (``terms`` a
    :data:`~pipeline.mpc.sqp.records.Terms`) into ``bufs`` (:data:`~pipeline.mpc.sqp.records.Buffers`)."""
    n_av, e, states, c, bb, s, g0, h, spacing, observer = start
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
    bufs.f[:, :] = f
    bufs.offs[:, :] = offs
    bufs.aM[:, :] = aM
    bufs.lo[:, :] = lo
    bufs.hi[:, :] = hi


@njit(cache=True)
def _tail_into(x, A, lo, soft0, nx, first, ok, margin, outs):
    """:func:`step_tail` into ``outs``, the step's outputs ``(acc, slack_sum, slack_max, fallback, margin_1)``: a plain
    tuple, not a record, because it is made afresh every step (what ``solve`` returns), and a named tuple takes
    several times a tuple's time to make (docs/benchmarks.md, "Measured once")."""
    acc, slack_sum, slack_max, fallback, margin_1 = step_tail(x, A, lo, soft0, nx, first, ok, margin)
    outs[0][:, :] = acc
    outs[1][:] = slack_sum
    outs[2][:] = slack_max
    outs[3][:] = fallback
    outs[4][:] = margin_1


@njit(cache=True)
def plain_fused(ws, step, mv, vec, measured, bufs, x, status, ok, outs):
    """A nominal or CSM step (``step`` a :data:`~pipeline.mpc.sqp.records.PlainStep`): the prediction's start,
    :func:`step_terms`, :func:`plain_step`, :func:`step_tail` into ``outs``
    (:func:`_tail_into`); the number of rollouts whose QP failed."""
    _front(mv, vec, measured, step.start, step.terms, bufs)
    plain_step(ws, bufs.f, bufs.hi, bufs.lo, step.H, step.Ax, step.sense, x, status)
    bad = 0
    for b in range(x.shape[0]):
        ok[b] = status[b] > 0
        bad += not ok[b]
    _tail_into(x, step.A3, bufs.lo, step.soft0, x.shape[1], step.controls, ok, step.margin, outs)
    return bad


@njit(cache=True)
def gp_fused(ws, step, mv, vec, measured, bufs, gbufs, state, prev, x, status, iters, okv, outs):
    """A GP-MPC step (``QPController._solve_gp`` and ``_advance`` in one call): the prediction's start,
    :func:`step_terms`, :func:`gp_first`, for a correlated chance constraint the measured deviation, the
    margins (:func:`pipeline.mpc.chance.margin_loop`) and :func:`conditioned_bounds`, then :func:`gp_advance`
    and :func:`step_tail`; the number of rollouts not solved.

    ``step`` is the step's constants (a :data:`~pipeline.mpc.sqp.records.GPStep`: the correlation's
    ``measured_z`` is also the margins' ``conditional``, their ``z_p`` and ``dd`` are ``step.first``'s);
    ``gbufs`` (:data:`~pipeline.mpc.sqp.records.GPBuffers`) receive the step's rows and chance-constraint terms,
    ``state`` (:data:`~pipeline.mpc.sqp.records.Rollouts`) each rollout's place in the SQP, ``outs`` the step's
    outputs (:func:`_tail_into`).
    """
    start, gp, prob, fst, corr = step.start, step.gp, step.prob, step.first, step.corr
    _front(mv, vec, measured, start, step.terms, bufs)
    offs, aM, lo = bufs.offs, bufs.aM, bufs.lo
    A = gbufs.A
    hv0 = prob.hv0
    nx = x.shape[1]
    ax, grad, hess, var_d, margin, base = gp_first(prev, fst.shift, aM, offs, gp, fst.A2, fst.prior, fst.z, fst.dd,
                                                   fst.std, A, lo, hv0, nx)
    vh0, e0 = corr.vh0, corr.e0
    B = x.shape[0]
    if corr.correlated:
        z = np.zeros(B)
        if corr.measured_z:
            model = np.empty(B)
            for b in range(B):
                if corr.arx_start:
                    model[b] = vec[b, vh0]
                else:
                    vh = (vec[b, vh0 + 1], vec[b, vh0 + 2], vec[b, vh0 + 3], vec[b, vh0 + 4])
                    vl = (vec[b, vh0 + 5], vec[b, vh0 + 6], vec[b, vh0 + 7], vec[b, vh0 + 8])
                    if corr.spacing:
                        ep = (vec[b, e0 + 1], vec[b, e0 + 2], vec[b, e0 + 3], vec[b, e0 + 4])
                        model[b] = arx_recursion(start.c, start.b, vh, vl, start.s, ep)
                    else:
                        model[b] = arx_recursion(start.c, start.b, vh, vl)
            z = measured_deviation(np.ascontiguousarray(measured[:, 0]), model,
                                   np.ascontiguousarray(vec[:, vh0 + 1]), np.ascontiguousarray(vec[:, vh0 + 5]),
                                   corr.ls, gp.Zs, gp.w, gp.c, fst.A2, fst.prior, corr.noise)
            gbufs.z_now[:] = z
        margin, shift = margin_loop(var_d, corr.noise, gp.T, corr.C, corr.rho_j, corr.first, corr.measured_z, z,
                                    fst.dd, fst.z, corr.tail, corr.rho_N, corr.one_minus_rho)
        base = conditioned_bounds(lo, base, offs, margin, shift, nx + hv0)
        gbufs.shift[:, :] = shift
    gbufs.var_d[:, :] = var_d
    gbufs.margin[:, :] = margin
    gbufs.base[:, :] = base
    state.stage[:] = 0
    gp_advance(ws, step, state, bufs, A, base, Linearisation(ax, grad, hess, state.curved), x, status, iters)
    bad = 0
    ok, done = state.ok, state.done
    for b in range(B):
        okv[b] = (ok[b] and done[b]) if step.max_iter > 1 else ok[b]
        bad += not okv[b]
    _tail_into(x, A, lo, prob.soft0, nx, step.controls, okv, margin, outs)
    return bad
