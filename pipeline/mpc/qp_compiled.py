"""The controller step in one compiled call: the arguments :mod:`pipeline.mpc.sqp.fused` takes, built once.

:class:`CompiledPath` holds the part of :class:`pipeline.mpc.qp.QPController` that hands a step to
:func:`pipeline.mpc.sqp.fused.plain_fused` (nominal, CSM) or :func:`~pipeline.mpc.sqp.fused.gp_fused`
(GP-MPC), DAQP called from compiled code (:mod:`pipeline.mpc.daqp_c`).  The constant arguments are built
once per controller (:meth:`~CompiledPath._compiled_args`), the prediction-start ones once per batch, and
the overload the first step resolved is called from then on (:func:`pipeline.mpc.sqp.fused.resolved`).
The numbers are those of :mod:`pipeline.mpc.qp_reference`, bit for bit.
"""

import numpy as np

from pipeline.mpc.qp_reference import LINE_SEARCH
from pipeline.mpc.sqp.fused import gp_fused, plain_fused, resolved

_NO5 = np.zeros((0, 5))
_F8 = np.dtype(np.float64)


class CompiledPath:
    """The compiled path of :class:`pipeline.mpc.qp.QPController` (a mixin: the controller holds the state)."""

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

    def _solve_compiled(self, m, x, status, iters):
        """:meth:`solve`'s work up to the IPOPT fallbacks in one compiled call (:func:`pipeline.mpc.sqp.fused.plain_fused`,
        :func:`~pipeline.mpc.sqp.fused.gp_fused`), the calls the ``daqp.Model`` path makes, in its order.

        Returns ``(m, ok, bad, tail, offs, lo, A, margin, var_d)``: the measurements as the prediction uses
        them, the rollouts solved and how many were not, :func:`~pipeline.mpc.sqp.fused.step_tail`'s outputs, and what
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
