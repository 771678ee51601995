"""The MPC step as a condensed QP solved by DAQP: nominal, GP-MPC (eq. 21) and CSM (eq. 22).

The QP data come from :class:`pipeline.mpc.condense.Problem` (the states eliminated, built once per
controller); this module solves them step by step.

:class:`Problem` builds those affine maps once per controller by running the
recursions on coefficient vectors (the ARX through :meth:`ARX.step`, the one
recursion of the code base), and from them the fixed Hessian ``H``, the map
``f = F m`` of the linear term and the constraint rows
``lb - A_m m <= A_x x <= ub - A_m m``: the velocity bounds (hard), the AV-AV
and HV-AV gaps (soft).  The soft constraints are DAQP's own: a violation ``s``
costs ``l1 s + l2 s^2``, exactly the explicit slacks of the CasADi controller
(``mpc.slack``), without the slack variables (20 variables instead of 40 for
N = 10 and two AVs).  Nominal and CSM are then QPs whose data change only
through ``f`` and the bounds.

**GP-MPC.**  The GP mean of (21e) is linearised along a plan ``x_bar``:
``mu(a_j) ~= mu(a_j(x_bar)) + grad mu . (a_j(x) - a_j(x_bar))``, which changes
the HV-gap rows of ``A_x`` and their bounds.  The first plan is the previous
solution shifted by one step (zeros at the first step).  The step is solved
when

* the HV-gap rows are inactive at the QP's solution (zero multipliers) and the
  exact constraint, with the GP mean evaluated at the solution, holds there: the
  solution then minimises a relaxation and is feasible, so it is the optimum; or
* the plan is a fixed point: no acceleration moves more than ``qp_tol`` when the
  mean is linearised again at the solution.  A fixed point satisfies the KKT
  conditions of the nonlinear problem that the CasADi controller solves with
  IPOPT (the linearised constraint and its gradient are exact there).

Otherwise the solution becomes the next plan, for at most ``qp_max_iter`` QPs
(``qp_max_iter = 1``: a real-time iteration, one QP at the shifted plan, no check).
The variance of (21f) is taken along the shifted plan, as in the CasADi
controller's ``plan`` mode, so the margin (21h) is known before the first QP.

**Lockstep.**  :meth:`QPController.solve` takes the measurements of ``B``
rollouts: the linear terms, bounds and linearisations are computed for all of
them at once, then each rollout's QP is solved by its own DAQP workspace
(``daqp.Model``), warm-started from its own previous active set.  A rollout's
sequence of QPs depends only on its own states.  A step whose QP fails or whose
linearisation does not converge is solved again by the CasADi IPOPT controller
from the same plan (counted as a fallback).
"""

import daqp
import numpy as np

from pipeline.mpc import chance, daqp_c
from pipeline.mpc.condense import Problem
from pipeline.mpc.linearise import (
    line_search,
    linearise,
    measured_deviation,
    rows_times,
    sqp_prepare,
)
from pipeline.mpc.observer import PredictionStart
from pipeline.mpc.sqp import conditioned_bounds, gp_first, gp_fused, plain_fused, resolved, step_tail, step_terms

DAQP_SETTINGS = {"primal_tol": 1e-10, "dual_tol": 1e-12, "iter_limit": 1000}
LINE_SEARCH = 12   # halvings of an SQP step at most
_NO5 = np.zeros((0, 5))
_F8 = np.dtype(np.float64)




class QPController:
    """An MPC of kind ``nominal``, ``gp`` or ``csm`` as a condensed QP (see module doc).

    Parameters
    ----------
    kind : {"nominal", "gp", "csm"}
    settings : Settings
        ``solver`` must be ``"qp"``.
    arx : ARX
        The HV nominal model (eq. 3); unused by ``csm``.
    gp : PortableGP, optional
        The discrepancy GP (required by ``gp``; SE kernel, the latent variance from ``A`` or ``L``).
    spacing : DiscreteHuman, optional
        The HV answers the gap in the prediction (21d) (:mod:`pipeline.mpc.condense`); its ARX is ``arx``.
    compiled : bool, optional
        Solve the QPs from compiled code (:mod:`pipeline.mpc.daqp_c`, :mod:`pipeline.mpc.sqp`) rather than
        through ``daqp.Model``; the numbers are the same bit for bit.  Default: wherever
        :func:`pipeline.mpc.daqp_c.available` says it can; ``False`` forces ``daqp.Model``.

    Examples
    --------
    >>> from pipeline.mpc.plant import Plant
    >>> from pipeline.mpc.settings import Settings
    >>> ctrl = QPController("csm", Settings())
    >>> acc, info = ctrl.solve(Plant(None, None, 0.1, [0.0, -20.0], -40.0).measure([20.0] * 10))
    >>> acc.shape, bool(info["success"][0])
    ((1, 2), True)
    """

    def __init__(self, kind, settings, arx=None, gp=None, spacing=None, compiled=None):
        if settings.solver != "qp":
            raise ValueError("QPController needs settings.solver = 'qp' (use Controller for sqp/ipopt)")
        if kind == "gp" and gp is None:
            raise ValueError("the gp controller needs a GP")
        self.kind, self.s, self.arx, self.gp = kind, settings, arx, gp
        self.spacing = spacing if kind != "csm" else None
        self.problem = P = Problem(kind, settings, arx, lengthscale=gp.lengthscale if kind == "gp" else (1.0, 1.0),
                                   spacing=self.spacing)
        # (21d) from the controller's own ARX filter of the last AV, or from the measured HV velocities
        self._start = PredictionStart(arx if kind != "csm" else None, settings.prediction_start == "arx", self.spacing)
        self._gw = np.ones(settings.N)      # stage weights of the GP terms: the measured start holds stage 0's
        if settings.prediction_start == "measured":
            self._gw[0] = 0.0
        if kind == "gp":
            # the GP in lengthscale units: k = sf^2 exp(-|a' - Z'|^2 / 2), a' = a / l
            A = gp.A if gp.A is not None else _inverse_from_cholesky(gp.L)
            self._Zs = np.ascontiguousarray(gp.Z / gp.lengthscale)
            self._ls = np.ascontiguousarray(np.broadcast_to(np.asarray(gp.lengthscale, dtype=float), (2,)))
            self._w = gp.outputscale * np.asarray(gp.w, dtype=float)
            self._A = gp.outputscale**2 * np.asarray(A, dtype=float)
            self._prior = gp.outputscale + gp.jitter
            self._Ax_hv = np.ascontiguousarray(P.Ax[P.hv])
            self._T2before = settings.T**2 * P.before             # T^2 * (sum over the stages j <= i)
            self._Tbefore = settings.T * P.before
            self._tol_r = settings.qp_tol * P.h_min               # stationarity residual ~ h_min x distance
            self._margins = chance.Margins(settings, P.z) if settings.correlated else None
        self._reference = None
        # DAQP called from compiled code (pipeline.mpc.daqp_c) where it can be, else through daqp.Model
        self.compiled = daqp_c.available()[0] if compiled is None else bool(compiled) and daqp_c.available()[0]
        if self.compiled:     # the compiled step's constant arguments (_solve_compiled)
            self._compiled_args(gp)
        self._ws = None
        self._no_plan = np.zeros((0, self.problem.nx))
        self.reset(1)

    def _compiled_args(self, gp):
        P, s = self.problem, self.s
        arx, sp = self._start.arx, self.spacing
        self._c = np.asarray(arx.c, dtype=float) if arx is not None else np.zeros(4)
        self._b = np.asarray(arx.b, dtype=float) if arx is not None else np.zeros(4)
        self._s4 = np.asarray(sp.s, dtype=float) if sp is not None else np.zeros(4)
        self._terms = (P.WmR, P.nx, P.nfo, P.lo0, P.hi0)
        self._A3 = P.Ax[None]
        if self.kind != "gp":
            return
        self._gp_args = (self._Zs, self._w, float(gp.mean_constant), P.RaX, self._Ax_hv, float(s.T), self._gw)
        self._prob_args = (P.H, P.Ax, P.sense, int(P.hv.start), int(P.soft.start), float(s.slack_l1),
                           float(s.slack_l2), 0.1 * P.h_min)
        self._first_args = (P.shift, self._A, float(self._prior), float(P.z), float(s.delta + s.delta_ext),
                            s.tightening == "std")
        noise = float(gp.noise) if s.deviation_noise else 0.0
        mg, N = self._margins, s.N
        if mg is None:
            C, rho_j, first, rho_N = np.zeros((N, N)), np.zeros(N), 0, 0.0
        else:               # the margins' z_p is P.z and their dd delta + delta_ext: _first_args' (Margins(s, P.z))
            C, rho_j, first, rho_N = mg.C, mg.rho_j, mg.first, float(mg.rho_N)
        self._corr_args = (bool(s.correlated), bool(s.residual_measured), s.prediction_start == "arx", self._ls, noise,
                           C, rho_j, int(first), bool(s.residual_tail), rho_N,
                           float(1.0 - s.residual_rho) if mg is not None else 1.0)

    # -- rollouts ------------------------------------------------------------
    def reset(self, batch):
        """Start ``batch`` new rollouts: no warm start, fresh DAQP workspaces."""
        self.batch = int(batch)
        if self.compiled:
            if self._ws is not None:
                self._ws.close()
            P = self.problem
            self._ws = daqp_c.Workspaces(self.batch, P.nx, P.nx + P.ng, DAQP_SETTINGS, 0.5 / self.s.slack_l2,
                                         self.s.slack_l1)
            B, nb, N = self.batch, P.nfo - P.nx, self.s.N
            # the compiled step's buffers: f, offs, aM, lo, hi; the GP-MPC's rows, var_d, margin, base, shift, z_now
            self._bufs = (np.empty((B, P.nx)), np.empty((B, nb)), np.empty((B, P.WmR.shape[1] - P.nfo)),
                          np.empty((B, nb)), np.empty((B, nb)))
            if self.kind == "gp":
                self._gbufs = (np.repeat(P.Ax[None], B, axis=0), np.empty((B, N)), np.empty((B, N)),
                               np.empty((B, N)), np.zeros((B, N)), np.zeros(B))
                self._sqp = (np.zeros(B, dtype=np.int64), np.zeros(B, dtype=bool), np.zeros(B, dtype=bool),
                             np.zeros((B, N)), np.zeros(B, dtype=bool), np.ones(B, dtype=bool), np.full(B, np.nan),
                             np.arange(B))
        self._models = [None] * self.batch
        self._h_changed = [False] * self.batch
        self._A_buf = None          # (B, ng, nx): the GP-MPC's constraint rows, HV rows rewritten every QP
        self._prev = None
        self._plan_of = None
        self.effective = None       # the last step's measurements as the prediction uses them
        self.chance = None          # the last step's (margin, shift, z_now) of a correlated chance constraint
        self._start.reset(self.batch)
        self._pre = None            # the compiled step's prediction-start arguments (its history, its observer)
        self._fused = None          # the compiled step's overload for this batch's argument types (sqp.resolved)

    @property
    def plan(self):
        """The warm start of the last step (B, nx): the previous solutions shifted by one stage (zeros at
        the first step), where the GP-MPC linearised its mean and took its variance."""
        prev = self._plan_of
        return np.zeros((self.batch, self.problem.nx)) if prev is None else prev[:, self.problem.shift]

    def _reference_controller(self):
        if self._reference is None:
            from dataclasses import replace

            # CasADi: imported only when a step needs it
            from pipeline.mpc.nlp import Controller

            self._reference = Controller(self.kind, replace(self.s, solver="ipopt"), arx=self.arx, gp=self.gp,
                                         spacing=self.spacing)
        return self._reference

    # -- one step of every rollout ---------------------------------------------
    def solve(self, m):
        """One step of every rollout.

        Parameters
        ----------
        m : Measurements
            ``B`` rollouts; ``reset(B)`` is called when the batch size changes.

        Returns
        -------
        acc : ndarray (B, n_av)
            First control of each rollout.
        info : dict of ndarray (B,)
            ``iterations`` (QPs solved), ``success``, ``fallback`` (solved again by IPOPT),
            ``slack_sum``, ``slack_max`` (violation of the soft gap constraints, m), ``margin_1``
            (the first stage's HV margin), ``status`` (DAQP exit flag; 0 where IPOPT answered).
        """
        P = self.problem
        B = len(m)
        if B != self.batch:
            self.reset(B)
        self._plan_of = self._prev
        x = np.empty((B, P.nx))
        status = np.empty(B, dtype=np.int64)
        iters = np.empty(B, dtype=np.int64)
        iters.fill(1)               # (np.ones costs 2 us: 5 times np.empty and fill)
        tail = None
        if self.compiled:
            m, ok, bad, tail, offs, lo, A, margin, var_d = self._solve_compiled(m, x, status, iters)
        else:
            # the controller's own ARX states, the measured spacing errors
            m = self._start.prepare(m)
            f, offs, self._aM, lo, hi = step_terms(m.vector, P.WmR, P.nx, P.nfo, P.lo0, P.hi0)
            if self.kind == "gp":
                ok, margin, var_d = self._solve_gp(m, f, offs, lo, hi, x, status, iters)
                A = self._A_buf
            else:
                for b in range(B):
                    x[b], status[b], _ = self._qp(b, f[b], None, hi[b], lo[b])
                ok, A, margin, var_d = status > 0, P.Ax[None], P.delta_margin, None
            bad = not ok.all()
        self.effective = m
        success = np.empty(B, dtype=bool)
        success.fill(True)
        if bad:
            for b in np.flatnonzero(~ok):
                ref = self._reference_controller()
                ch = None if self.chance is None else tuple(c[b] for c in self.chance[:2])
                xr, success[b] = ref.solve_from(m.row(b), self.plan[b], None if var_d is None else var_d[b], ch)
                x[b] = xr[:P.nx]
                status[b] = 0
                # the next step sets its DAQP workspace up afresh
                if self.compiled:
                    self._ws.renew(b)
                else:
                    self._models[b] = None
            tail = None
        self._prev = x
        self._last = (m.vector, x, offs, var_d)
        # violation of the soft gap rows at the solution (the slacks of the CasADi formulation)
        if tail is None:
            tail = step_tail(x, A, lo, P.soft.start, P.nx, P.first, ok, margin)
        acc, slack_sum, slack_max, fallback, margin_1 = tail
        info = {"iterations": iters, "success": success, "fallback": fallback, "slack_sum": slack_sum,
                "slack_max": slack_max, "margin_1": margin_1, "status": status}
        return acc, info

    def _solve_compiled(self, m, x, status, iters):
        """:meth:`solve`'s work up to the IPOPT fallbacks in one compiled call (:func:`pipeline.mpc.sqp.plain_fused`,
        :func:`~pipeline.mpc.sqp.gp_fused`), the calls the ``daqp.Model`` path makes, in its order.

        Returns ``(m, ok, bad, tail, offs, lo, A, margin, var_d)``: the measurements as the prediction uses
        them, the rollouts solved and how many were not, :func:`~pipeline.mpc.sqp.step_tail`'s outputs, and what
        a fallback needs to recompute them (the step's buffers, overwritten by the next step)."""
        P, s, st = self.problem, self.s, self._start
        mv = m.vector
        if not (mv.dtype is _F8 and mv.flags.c_contiguous):    # the types the step's overload was resolved for
            mv = np.ascontiguousarray(mv, dtype=np.float64)
        B = len(mv)
        hist, obs = st.history, st.observer
        if hist is None and obs is None:
            vec = mv
        else:
            vec = np.empty((B, mv.shape[1] + (6 if hist is not None else 0)))
        if obs is not None:
            measured = np.empty((B, 5))
        elif self.kind == "gp" and s.residual_measured:
            measured = np.ascontiguousarray(m.measured, dtype=np.float64)
        else:
            measured = _NO5
        sp = self.spacing
        if self._pre is None:       # the same arrays until the next reset (the compiled step updates them in place)
            self._pre = (m.n_av, hist.e if hist is not None else _NO5, obs.states if obs is not None else _NO5,
                         self._c, self._b, self._s4, float(sp.g0) if sp is not None else 0.0,
                         float(sp.h) if sp is not None else 0.0, hist is not None, obs is not None)
            if self.kind == "gp":
                self._corr = self._corr_args + (2 * m.n_av + 1, 2 * m.n_av + 10 + m.n_ref, sp is not None)
        pre = self._pre
        ok = np.empty(B, dtype=bool)
        outs = (np.empty((B, len(P.first))), np.empty(B), np.empty(B), np.empty(B, dtype=bool), np.empty(B))
        bufs = self._bufs
        if self.kind == "gp":
            prev = self._prev if self._prev is not None else self._no_plan
            args = (self._ws.state, self._sqp, mv, vec, measured, pre, self._terms, bufs, self._gbufs, prev,
                    self._first_args, self._gp_args, self._prob_args, self._corr, P.first, x, status, iters, ok, outs,
                    s.qp_max_iter, s.qp_tol, self._tol_r, LINE_SEARCH)
            fused = gp_fused
        else:
            args = (self._ws.state, mv, vec, measured, pre, self._terms, bufs, P.H, P.Ax, self._A3, P.sense,
                    P.soft.start, P.first, P.delta_margin, x, status, ok, outs)
            fused = plain_fused
        if self._fused is None:     # every argument keeps its type until the next reset (the guard on mv above)
            self._fused = resolved(fused, args)
        bad = self._fused(*args)
        if self.kind == "gp":
            A, var_d, margin, _, shift, z = self._gbufs
            if self._corr_args[0]:
                self.chance = (margin, shift, z if s.residual_measured else None)
        else:
            A, margin, var_d = self._A3, P.delta_margin, None
        if vec is not m.vector:
            m = m._copy(vec)
            if obs is not None:
                m._measured = measured
        return m, ok, bad, outs, bufs[1], bufs[3], A, margin, var_d

    def _solve_gp(self, m, f, offs, lo, hi, x, status, iters):
        """The GP-MPC's QPs (module doc); fills ``x``, ``status``, ``iters``; ``(ok, margin, var_d)``."""
        P, s = self.problem, self.s
        B, hvb = len(x), P.hvb
        if self._A_buf is None:
            self._A_buf = np.repeat(P.Ax[None], B, axis=0)
        A, aM = self._A_buf, self._aM
        prev = self._prev if self._prev is not None else self._no_plan
        ax, grad, hess, var_d, margin, base = gp_first(prev, P.shift, P.RaX, aM, offs, self._Zs, self._w,
                                                       self.gp.mean_constant, self._A, self._prior, self._Ax_hv, s.T,
                                                       self._gw, P.z, s.delta + s.delta_ext, s.tightening == "std", A,
                                                       lo, P.hv.start, P.nx)
        self.chance = None
        if s.correlated:     # the chance constraint of pipeline.mpc.chance replaces eq. (21f)'s independent sum
            z_now = self._measured_residual(m) if s.residual_measured else None
            margin, shift = self._margins(var_d, self.gp.noise, z_now)
            base = conditioned_bounds(lo, base, offs, margin, shift, hvb.start)
            self.chance = (margin, shift, z_now)
        lams = [None] * B
        for b in range(B):
            x[b], status[b], lams[b] = self._qp(b, f[b], A[b], hi[b], lo[b])
        ok = status > 0
        if s.qp_max_iter > 1:
            mu = np.maximum(-np.array(lams)[:, hvb], 0.0)
            lin = {"ax": ax, "grad": grad, "hess": hess, "curved": np.zeros(B, dtype=bool)}
            ok = self._iterate(x, A, f, lo, hi, base, aM, status, iters, mu, ok, lin)
        return ok, margin, var_d

    def predict_hv(self):
        """The HV position the last step predicts at stages 1..N and its standard deviation, each (B, N).

        The mean is the prediction (21d)-(21e) at the solution (with the measured deviation's shift for a
        correlated chance constraint); the standard deviation the one the chance constraint (21h) uses."""
        P, s = self.problem, self.s
        mv, x, offs, var_d = self._last
        gap = rows_times(x, P.Ax[P.hv].T) + offs[:, P.hvb]          # p_last - mu without the GP terms
        p_last = rows_times(x, P.PLx) + rows_times(mv, P.PLm)
        mu = p_last - gap
        sd = np.zeros_like(mu)
        if self.kind == "gp":
            ax, aM = rows_times(x, P.RaX), rows_times(mv, P.RaM)
            g = linearise(ax, aM, self._Zs, self._w, self.gp.mean_constant, P.RaX, self._Ax_hv, s.T, self._gw)[0]
            mu = mu + g @ self._Tbefore
            if self.chance is not None:
                mu = mu + self.chance[1]
                sd = np.sqrt(chance.moments(var_d, self.gp.noise, s, self.chance[2])[0])
            else:
                sd = np.sqrt(s.T**2 * ((var_d * self._gw) @ P.before))
        return mu, sd

    def _measured_residual(self, m):
        """The HV deviation measured at this step, standardised: ``(v~_k - prediction made at k-1) / s``.

        The prediction of ``v~_k`` is the model's one-step prediction (eq. 3 from the prediction's start
        states, plus the GP mean at ``a_{k-1}``); ``s`` the deviation's standard deviation there."""
        s = self.s
        vh, vl = m.vh_hist, m.vl_hist
        if s.prediction_start == "arx":      # the model's velocity at k: the ARX state plus the GP at its input
            model = vh[:, 0]
        else:                               # one step of eq. (3) from the measured velocities
            model = self._start.one_step(vh, vl, m.e_hist)
        # the GP at a_{k-1} = (v^H_{k-1}, v^{N_a}_{k-1}) and the deviation's sd there (chance.stage_sd)
        return measured_deviation(np.ascontiguousarray(m.measured[:, 0]), np.ascontiguousarray(model),
                                  np.ascontiguousarray(vh[:, 1]), np.ascontiguousarray(vl[:, 0]), self._ls, self._Zs,
                                  self._w, self.gp.mean_constant, self._A, self._prior,
                                  self.gp.noise if s.deviation_noise else 0.0)

    def _iterate(self, x, A, f, lo, hi, base, aM, status, iters, mu, ok, lin):
        """SQP on the GP mean until each rollout's step is solved (module doc).

        After each QP the exact HV constraint and the Lagrangian's gradient are evaluated at the
        solution with the QP's multipliers ``mu`` (:func:`pipeline.mpc.linearise.solved`): the step is
        solved when every HV row's exact value is the one the QP enforced (or both hold with room) and
        the stationarity residual vanishes, to ``qp_tol``.  Otherwise the mean is linearised again
        there, its curvature weighted by ``mu`` added to the Hessian (the Lagrangian's; where that is not
        positive definite, as much of it as keeps the eigenvalues at ``0.1 h_min``:
        :func:`pipeline.mpc.linearise.convexified`), and the QP's step is taken as far as it decreases the
        exact-penalty objective (:func:`pipeline.mpc.linearise.merit`: halving it up to ``LINE_SEARCH``
        times), which keeps the iteration from cycling where the soft HV constraint switches between held
        and violated.
        An iteration is two compiled calls (:func:`~pipeline.mpc.linearise.sqp_prepare` before the QPs,
        :func:`~pipeline.mpc.linearise.line_search` after them) around the rollouts' DAQP solves.
        """
        P, s = self.problem, self.s
        hvb = P.hvb
        done_all = np.zeros(len(x), dtype=bool)
        full = np.ones(len(x), dtype=bool)       # the last step was the QP's own solution (the KKT test applies)
        phi_at = np.full(len(x), np.nan)         # the exact-penalty objective at x, once a line search computed it
        todo = np.flatnonzero(ok)
        while todo.size:
            done, go, kind, W, C = sqp_prepare(todo, x, aM, self._Zs, self._w, self.gp.mean_constant, P.RaX,
                                               self._Ax_hv, s.T, self._gw, A, P.hv.start, lo, base, mu, lin["ax"],
                                               lin["grad"], lin["hess"], lin["curved"], full, iters, s.qp_max_iter,
                                               s.qp_tol, self._tol_r, P.H, P.nx, 0.1 * P.h_min)
            done_all[todo[done]] = True
            rs = np.flatnonzero(go)
            if rs.size == 0:
                break
            tg = todo[rs]
            xq = np.empty((len(tg), P.nx))
            for i, (r, b) in enumerate(zip(rs, tg)):
                if kind[r] == 0:     # no curvature: the problem's Hessian
                    xq[i], status[b], lam = self._qp(b, f[b], A[b], hi[b], lo[b])
                else:                # H + C, or where that is not positive definite its convexification
                    xq[i], status[b], lam = self._qp(b, f[b] - C[r] @ x[b], A[b], hi[b], lo[b], W[r])
                iters[b] += 1
                if status[b] <= 0:
                    ok[b] = False
                mu[b] = np.maximum(-lam[hvb], 0.0)
            line_search(tg, x, xq, phi_at, full, f, lo, base, aM, P.H, P.Ax, self._Zs, self._w, self.gp.mean_constant,
                        P.RaX, self._Ax_hv, s.T, self._gw, P.soft.start, P.hv.start, s.slack_l1, s.slack_l2, LINE_SEARCH)
            todo = tg[ok[tg]]
        return ok & done_all

    def _qp(self, b, f, A, hi, lo, H=None):
        """Solve rollout ``b``'s QP in its own DAQP workspace (set up on its first step); ``(x, flag, lam)``.

        ``A`` None: the problem's constraint rows; ``H``: a Hessian other than the problem's for this
        QP (the SQP iterations)."""
        P = self.problem
        model = self._models[b]
        if model is None:
            model = daqp.Model()
            model.settings = DAQP_SETTINGS
            flag, _ = model.setup(P.H if H is None else H, f, P.Ax if A is None else A, hi, lo, P.sense)
            n = P.nx + P.ng
            model.soft_weights(rho_l=np.full(n, 0.5 / self.s.slack_l2), rho_u=np.full(n, 0.5 / self.s.slack_l2),
                               w_l=np.full(n, self.s.slack_l1), w_u=np.full(n, self.s.slack_l1))
            self._models[b] = model
            self._h_changed[b] = H is not None
            if flag < 0:
                return np.zeros(P.nx), flag, np.zeros(n)
        elif H is not None or self._h_changed[b]:
            model.update(H=P.H if H is None else H, f=f, A=P.Ax if A is None else A, bupper=hi, blower=lo)
            self._h_changed[b] = H is not None
        elif A is None:
            model.update(f=f, bupper=hi, blower=lo)
        else:
            model.update(f=f, A=A, bupper=hi, blower=lo)
        x, _, flag, info = model.solve()
        return x, flag, info["lam"]


def _inverse_from_cholesky(L):
    Linv = np.linalg.inv(L)
    return Linv.T @ Linv
