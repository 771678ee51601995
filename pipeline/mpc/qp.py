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
solution shifted by one step (zeros at the first step).  After each QP its
solution is tested against the nonlinear step's first-order conditions
(:mod:`pipeline.mpc.sqp.kkt`): every HV-gap row, with the GP mean evaluated at
the solution, is the one the QP enforced (or both hold), and the Lagrangian's
gradient with the QP's multipliers is that of the nonlinear problem, to
``qp_tol``.  Otherwise the mean is linearised again at the solution, the
Lagrangian's curvature enters the Hessian (convexified where it is not positive
definite, :mod:`pipeline.mpc.sqp.convexify`) and the next QP's step is taken as far as
it decreases the exact-penalty merit function (:mod:`pipeline.mpc.sqp.merit`): a
sequential quadratic program, for at most ``qp_max_iter`` QPs (``qp_max_iter =
1``: a real-time iteration, one QP at the shifted plan, no test).
The variance of (21f) is taken along the shifted plan, as in the CasADi
controller's ``plan`` mode, so the margin (21h) is known before the first QP.

**Lockstep.**  :meth:`QPController.solve` takes the measurements of ``B``
rollouts: the linear terms, bounds and linearisations are computed for all of
them at once, then each rollout's QP is solved by its own DAQP workspace
(``daqp.Model``), warm-started from its own previous active set.  A rollout's
sequence of QPs depends only on its own states.  A step whose QP fails or whose
linearisation does not converge is solved again by the CasADi IPOPT controller
from the same plan (counted as a fallback).

This module is the facade: the ``daqp.Model`` path, the executable specification, is
:mod:`pipeline.mpc.qp_reference`; the same step in one compiled call is
:mod:`pipeline.mpc.qp_compiled`.

References
----------
J. Nocedal, S. J. Wright, *Numerical Optimization*, 2nd ed., Springer, 2006, ch. 18 (SQP).
D. Arnström, A. Bemporad, D. Axehill, "A dual active-set solver for embedded quadratic programming using
recursive LDL^T updates", IEEE Trans. Automatic Control 67(8) (2022) 4362-4369 (DAQP).
"""

import numpy as np

from pipeline.mpc import chance, daqp_c
from pipeline.mpc.condense import Problem
from pipeline.mpc.observer import PredictionStart
from pipeline.mpc.qp_compiled import CompiledPath
from pipeline.mpc.qp_reference import DAQP_SETTINGS, ReferencePath
from pipeline.mpc.sqp.fused import step_tail, step_terms
from pipeline.mpc.sqp.linearise import linearise, rows_times
from pipeline.mpc.sqp.records import Buffers, GPBuffers, GPRows, QPData, Rollouts


class QPController(ReferencePath, CompiledPath):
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
            # the GP along the plan and the QP, as the SQP's pieces take them (pipeline.mpc.sqp.records)
            self._gp_rows = GPRows(self._Zs, self._w, float(gp.mean_constant), P.RaX, self._Ax_hv, float(settings.T),
                                   self._gw)
            self._qp_data = QPData(P.H, P.Ax, P.sense, int(P.hv.start), int(P.soft.start), float(settings.slack_l1),
                                   float(settings.slack_l2), 0.1 * P.h_min)
        self._reference = None
        # DAQP called from compiled code (pipeline.mpc.daqp_c) where it can be, else through daqp.Model
        self.compiled = daqp_c.available()[0] if compiled is None else bool(compiled) and daqp_c.available()[0]
        if self.compiled:     # the compiled step's constant arguments (_solve_compiled)
            self._compiled_args()
        self._ws = None
        self._no_plan = np.zeros((0, self.problem.nx))
        self.reset(1)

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
            self._bufs = Buffers(np.empty((B, P.nx)), np.empty((B, nb)), np.empty((B, P.WmR.shape[1] - P.nfo)),
                                 np.empty((B, nb)), np.empty((B, nb)))
            if self.kind == "gp":
                self._gbufs = GPBuffers(np.repeat(P.Ax[None], B, axis=0), np.empty((B, N)), np.empty((B, N)),
                                        np.empty((B, N)), np.zeros((B, N)), np.zeros(B))
                self._sqp = Rollouts(np.zeros(B, dtype=np.int64), np.zeros(B, dtype=bool), np.zeros(B, dtype=bool),
                                     np.zeros((B, N)), np.zeros(B, dtype=bool), np.ones(B, dtype=bool),
                                     np.full(B, np.nan), np.arange(B))
        self._models = [None] * self.batch
        self._h_changed = [False] * self.batch
        self._A_buf = None          # (B, ng, nx): the GP-MPC's constraint rows, HV rows rewritten every QP
        self._prev = None
        self._plan_of = None
        self.effective = None       # the last step's measurements as the prediction uses them
        self.chance = None          # the last step's (margin, shift, z_now) of a correlated chance constraint
        self._start.reset(self.batch)
        self._step = None           # the compiled step's constants for this batch (CompiledPath._step_record)
        self._fused = None          # the compiled step's overload for this batch's argument types (qp_compiled.resolved)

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
        iters.fill(1)               # (np.empty and fill: a fraction of np.ones' cost at this size)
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
            g = linearise(ax, aM, self._gp_rows)[0]
            mu = mu + g @ self._Tbefore
            if self.chance is not None:
                mu = mu + self.chance[1]
                sd = np.sqrt(chance.moments(var_d, self.gp.noise, s, self.chance[2])[0])
            else:
                sd = np.sqrt(s.T**2 * ((var_d * self._gw) @ P.before))
        return mu, sd


def _inverse_from_cholesky(L):
    Linv = np.linalg.inv(L)
    return Linv.T @ Linv
