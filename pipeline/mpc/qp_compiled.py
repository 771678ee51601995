"""The controller step in one compiled call: the arguments :mod:`pipeline.mpc.sqp.fused` takes, built once.

:class:`CompiledPath` holds the part of :class:`pipeline.mpc.qp.QPController` that hands a step to
:func:`pipeline.mpc.sqp.fused.plain_fused` (nominal, CSM) or :func:`~pipeline.mpc.sqp.fused.gp_fused`
(GP-MPC), DAQP called from compiled code (:mod:`pipeline.mpc.daqp_c`).  The step's constants are one record
(:mod:`pipeline.mpc.sqp.records`), its parts that do not depend on the batch built once per controller
(:meth:`~CompiledPath._compiled_args`), the whole on the batch's first step (:meth:`~CompiledPath._step_record`),
and the overload the first step resolved is called from then on (:func:`resolved`).
The numbers are those of :mod:`pipeline.mpc.qp_reference`, bit for bit.
"""

import numpy as np

from pipeline.mpc.qp_reference import LINE_SEARCH
from pipeline.mpc.sqp.fused import gp_fused, plain_fused
from pipeline.mpc.sqp.records import (
    Correlation,
    FirstQP,
    GPStep,
    PlainStep,
    Start,
    Terms,
)


def resolved(dispatcher, args):
    """The compiled overload of the numba ``dispatcher`` for the types of ``args`` (compiled or loaded from the cache
    when missing), to call directly: a call through the dispatcher first types every argument and tuple member to
    pick the overload, most of a :func:`~pipeline.mpc.sqp.fused.gp_fused` call's argument handling.  The caller
    keeps the arguments' types fixed (:meth:`pipeline.mpc.qp.QPController.reset` resolves it again)."""
    sig = tuple(dispatcher.typeof_pyval(a) for a in args)
    if sig not in dispatcher.overloads:
        dispatcher.compile(sig)
    return dispatcher.get_overload(sig)


_NO5 = np.zeros((0, 5))
_F8 = np.dtype(np.float64)


class CompiledPath:
    """The compiled path of :class:`pipeline.mpc.qp.QPController` (a mixin: the controller holds the state)."""

    def _compiled_args(self):
        """The step's constants that do not depend on the batch (the GP's rows and the QP are the controller's, for
        both paths): the prediction's terms and the first QP."""
        P, s = self.problem, self.s
        arx, sp = self._start.arx, self.spacing
        self._c = np.asarray(arx.c, dtype=float) if arx is not None else np.zeros(4)
        self._b = np.asarray(arx.b, dtype=float) if arx is not None else np.zeros(4)
        self._s4 = np.asarray(sp.s, dtype=float) if sp is not None else np.zeros(4)
        self._terms = Terms(P.WmR, P.nx, P.nfo, P.lo0, P.hi0)
        self._A3 = P.Ax[None]
        if self.kind != "gp":
            return
        self._first_qp = FirstQP(P.shift, self._A, float(self._prior), float(P.z), float(s.delta + s.delta_ext),
                                 s.tightening == "std")

    def _step_record(self, m):
        """The step's constants for the batch of ``m`` (:data:`~pipeline.mpc.sqp.records.PlainStep` or
        :data:`~pipeline.mpc.sqp.records.GPStep`), built on the batch's first step: the prediction's start holds
        its history and observer, and the correlation the places of the HV's states in ``m``'s vector."""
        P, s, st, sp = self.problem, self.s, self._start, self.spacing
        hist, obs = st.history, st.observer
        start = Start(m.n_av, hist.e if hist is not None else _NO5, obs.states if obs is not None else _NO5, self._c,
                      self._b, self._s4, float(sp.g0) if sp is not None else 0.0,
                      float(sp.h) if sp is not None else 0.0, hist is not None, obs is not None)
        if self.kind != "gp":
            return PlainStep(start, self._terms, P.H, P.Ax, self._A3, P.sense, P.soft.start, P.first, P.delta_margin)
        mg, N = self._margins, s.N
        if mg is None:
            C, rho_j, first, rho_N = np.zeros((N, N)), np.zeros(N), 0, 0.0
        else:               # the margins' z_p is P.z and their dd delta + delta_ext: the first QP's (Margins(s, P.z))
            C, rho_j, first, rho_N = mg.C, mg.rho_j, mg.first, float(mg.rho_N)
        corr = Correlation(bool(s.correlated), bool(s.residual_measured), s.prediction_start == "arx", self._ls,
                           float(self.gp.noise) if s.deviation_noise else 0.0, C, rho_j, int(first),
                           bool(s.residual_tail), rho_N, float(1.0 - s.residual_rho) if mg is not None else 1.0,
                           2 * m.n_av + 1, 2 * m.n_av + 10 + m.n_ref, sp is not None)
        return GPStep(start, self._terms, self._gp_rows, self._qp_data, self._first_qp, corr, P.first, s.qp_max_iter,
                      s.qp_tol, self._tol_r, LINE_SEARCH)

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
        if self._step is None:      # the same record until the next reset (the compiled step updates its arrays in place)
            self._step = self._step_record(m)
        ok = np.empty(B, dtype=bool)
        # the step's outputs, made afresh every step (what solve returns): a plain tuple (sqp.fused._tail_into)
        outs = (np.empty((B, len(P.first))), np.empty(B), np.empty(B), np.empty(B, dtype=bool), np.empty(B))
        bufs = self._bufs
        if self.kind == "gp":
            prev = self._prev if self._prev is not None else self._no_plan
            args = (self._ws.state, self._step, mv, vec, measured, bufs, self._gbufs, self._sqp, prev, x, status,
                    iters, ok, outs)
            fused = gp_fused
        else:
            args = (self._ws.state, self._step, mv, vec, measured, bufs, x, status, ok, outs)
            fused = plain_fused
        if self._fused is None:     # every argument keeps its type until the next reset (the guard on mv above)
            self._fused = resolved(fused, args)
        bad = self._fused(*args)
        if self.kind == "gp":
            A, var_d, margin, _, shift, z_now = self._gbufs
            if s.correlated:
                self.chance = (margin, shift, z_now if s.residual_measured else None)
        else:
            A, margin, var_d = self._A3, P.delta_margin, None
        if vec is not m.vector:
            m = m._copy(vec)
            if obs is not None:
                m._measured = measured
        return m, ok, bad, outs, bufs.offs, bufs.lo, A, margin, var_d
