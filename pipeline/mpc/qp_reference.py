"""The GP-MPC's QPs through ``daqp.Model``, one rollout at a time: the executable specification of the step.

:class:`ReferencePath` holds the part of :class:`pipeline.mpc.qp.QPController` that solves a step from
Python: the first linearisation and the chance constraint's margins (:meth:`~ReferencePath._solve_gp`),
the SQP iterations (:meth:`~ReferencePath._iterate`, on the compiled pieces of :mod:`pipeline.mpc.sqp`) and
each rollout's DAQP workspace (:meth:`~ReferencePath._qp`).  The compiled step
(:mod:`pipeline.mpc.qp_compiled`) makes the same calls in the same order and is tested against this path bit
for bit (tests/test_daqp_c.py).  The attributes it reads are set by :class:`~pipeline.mpc.qp.QPController`.
"""

import daqp
import numpy as np

from pipeline.mpc.sqp.fused import conditioned_bounds, gp_first
from pipeline.mpc.sqp.iteration import sqp_prepare
from pipeline.mpc.sqp.linearise import measured_deviation
from pipeline.mpc.sqp.merit import line_search
from pipeline.mpc.sqp.records import Linearisation

DAQP_SETTINGS = {"primal_tol": 1e-10, "dual_tol": 1e-12, "iter_limit": 1000}
LINE_SEARCH = 12   # halvings of an SQP step at most


class ReferencePath:
    """The ``daqp.Model`` path of :class:`pipeline.mpc.qp.QPController` (a mixin: the controller holds the state)."""

    def _solve_gp(self, m, f, offs, lo, hi, x, status, iters):
        """The GP-MPC's QPs (module doc); fills ``x``, ``status``, ``iters``; ``(ok, margin, var_d)``."""
        P, s = self.problem, self.s
        B, hvb = len(x), P.hvb
        if self._A_buf is None:
            self._A_buf = np.repeat(P.Ax[None], B, axis=0)
        A, aM = self._A_buf, self._aM
        prev = self._prev if self._prev is not None else self._no_plan
        ax, grad, hess, var_d, margin, base = gp_first(prev, P.shift, aM, offs, self._gp_rows, self._A, self._prior,
                                                       P.z, s.delta + s.delta_ext, s.tightening == "std", A, lo,
                                                       P.hv.start, P.nx)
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
            lin = Linearisation(ax, grad, hess, np.zeros(B, dtype=bool))
            ok = self._iterate(x, A, f, lo, hi, base, aM, status, iters, mu, ok, lin)
        return ok, margin, var_d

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
        solution with the QP's multipliers ``mu`` (:func:`pipeline.mpc.sqp.kkt.solved`): the step is
        solved when every HV row's exact value is the one the QP enforced (or both hold with room) and
        the stationarity residual vanishes, to ``qp_tol``.  Otherwise the mean is linearised again
        there, its curvature weighted by ``mu`` added to the Hessian (the Lagrangian's; where that is not
        positive definite, as much of it as keeps the eigenvalues at ``0.1 h_min``:
        :func:`pipeline.mpc.sqp.convexify.convexified`), and the QP's step is taken as far as it decreases the
        exact-penalty objective (:func:`pipeline.mpc.sqp.merit.merit`: halving it up to ``LINE_SEARCH``
        times), which keeps the iteration from cycling where the soft HV constraint switches between held
        and violated.
        An iteration is two compiled calls (:func:`~pipeline.mpc.sqp.iteration.sqp_prepare` before the QPs,
        :func:`~pipeline.mpc.sqp.merit.line_search` after them) around the rollouts' DAQP solves.
        """
        P, s = self.problem, self.s
        hvb = P.hvb
        done_all = np.zeros(len(x), dtype=bool)
        full = np.ones(len(x), dtype=bool)       # the last step was the QP's own solution (the KKT test applies)
        phi_at = np.full(len(x), np.nan)         # the exact-penalty objective at x, once a line search computed it
        todo = np.flatnonzero(ok)
        while todo.size:
            done, go, kind, W, C = sqp_prepare(todo, x, aM, self._gp_rows, self._qp_data, A, lo, base, mu, lin, full,
                                               iters, s.qp_max_iter, s.qp_tol, self._tol_r, P.nx)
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
            line_search(tg, x, xq, phi_at, full, f, lo, base, aM, self._gp_rows, self._qp_data, LINE_SEARCH)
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
