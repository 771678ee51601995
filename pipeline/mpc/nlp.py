"""MPC of the AVs ahead of a human driver in CasADi: nominal, GP-MPC (eq. 21) and CSM (eq. 22).

The reference formulation behind ``mpc.solver.name: sqp | ipopt`` (the default
``qp`` is :mod:`pipeline.mpc.qp`, which falls back to this controller's IPOPT
path on a step it cannot solve).  Each controller is one CasADi ``nlpsol`` built once; the measurements enter as
solver parameters, and every call is warm-started from the previous solution
shifted by one step (IPOPT: primal and dual; the SQP path: primal, see
``solve``).  The default solver is CasADi's ``sqpmethod`` with the DAQP
dual active-set QP solver (exact Hessian, regularised when indefinite): the problems are small and nearly quadratic, so
a warm-started SQP converges in one or two iterations.  Whenever it, or one of
its QPs, fails the step is solved again by IPOPT from the same start (counted
as a fallback), so every step returns the IPOPT answer at worst.

The problem itself (variables, eq. 21b-21h / 22, bounds) is :mod:`pipeline.mpc.formulation`.

**How the GP variance enters (21f).**  ``variance = "plan"`` (default):
``Sigma^d`` is the closed-form latent variance of the sparse GP evaluated
numerically along the previous plan shifted by one step (the HV states it
predicts) and passed as parameters, so (21h) is a known tightening per stage
while the GP mean (21e) stays symbolic.  ``variance = "symbolic"``: ``Sigma^d``
is a function of the decision variables, as eq. (21f) is written.  The plan
form is chosen because the variance's second derivatives dominate the cost
of every iteration (``bench_mpc`` records both forms' solve times) while the plan
one step old is an accurate stand-in for a slowly varying quantity; the
benchmark and the ``variance_effect`` metrics measure both.
"""

import casadi as ca
import numpy as np

from pipeline.mpc import chance
from pipeline.mpc.formulation import formulate, parameters
from pipeline.mpc.gp_casadi import gp_mean, gp_variance
from pipeline.mpc.observer import PredictionStart
from pipeline.mpc.measurement import Measurement, Measurements  # noqa: F401  (Measurement: re-exported)
from pipeline.mpc.settings import KINDS, Settings  # noqa: F401  (Settings: re-exported)

QPSOL_OPTIONS = {
    "qrqp": {"print_iter": False, "print_header": False, "error_on_fail": True},
    "qpoases": {"printLevel": "none", "error_on_fail": True},
    "daqp": {"error_on_fail": True},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True}, "error_on_fail": True},
}


class Controller:
    """One MPC of kind ``nominal``, ``gp`` or ``csm``, built once.

    Parameters
    ----------
    kind : {"nominal", "gp", "csm"}
    settings : Settings
    arx : ARX
        The HV nominal model (eq. 3); unused by ``csm``.
    gp : PortableGP, optional
        The discrepancy GP (required by ``gp``).
    spacing : DiscreteHuman, optional
        The HV answers the gap in the prediction (21d), as in :mod:`pipeline.mpc.condense`.
    """

    #: symbol type of the problem; the benchmark's reference formulation uses MX
    SYM = ca.SX

    def __init__(self, kind, settings, arx=None, gp=None, spacing=None):
        if kind not in KINDS:
            raise ValueError(f"unknown controller {kind!r}; use one of {', '.join(KINDS)}")
        if kind == "gp" and gp is None:
            raise ValueError("the gp controller needs a GP")
        if settings.solver not in ("sqp", "ipopt"):
            raise ValueError("Controller is the CasADi reference (solver sqp or ipopt); "
                             "solver 'qp' is pipeline.mpc.qp.QPController")
        self.kind, self.s, self.arx, self.gp = kind, settings, arx, gp
        self.spacing = spacing if kind != "csm" else None
        self._start = PredictionStart(arx if kind != "csm" else None, settings.prediction_start == "arx", self.spacing)
        self._build()
        self.reset(1)

    # -- problem (pipeline.mpc.formulation) and solvers -------------------------
    def _build(self):
        self.problem = formulate(self.kind, self.s, self.arx, self.spacing, self.gp_mean, self.gp_variance, self.SYM)
        self.solver = self._make_solver(self.s.solver)
        self._fallback = self._make_solver("ipopt") if self.s.solver == "sqp" else None
        self.nx, self.ng = self.problem.nx, self.problem.ng

    def _make_solver(self, which):
        s = self.s
        if which == "ipopt":
            opts = {
                "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                "ipopt.max_iter": s.max_iter, "ipopt.tol": s.tol,
                "ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
                "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.mu_init": 1e-4,
                "ipopt.linear_solver": "mumps",
            }
        elif which == "sqp":
            opts = {
                "qpsol": s.qpsol, "qpsol_options": QPSOL_OPTIONS.get(s.qpsol, {"error_on_fail": True}),
                "print_header": False, "print_iteration": False, "print_time": False, "print_status": False,
                "max_iter": s.sqp_max_iter, "tol_pr": s.tol, "tol_du": s.tol, "convexify_strategy": "regularize",
                "error_on_fail": False,
            }
        else:
            raise ValueError("settings.solver must be 'ipopt' or 'sqp'")
        if s.jit:
            opts.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"], "verbose": False}})
        return ca.nlpsol(f"mpc_{self.kind}_{which}", "ipopt" if which == "ipopt" else "sqpmethod", self.problem.nlp, opts)

    def gp_mean(self, a):
        """The GP mean of eq. (21e) as an expression (closed form)."""
        return gp_mean(self.gp, a)

    def gp_variance(self, a):
        """The GP latent variance of eq. (21f) as an expression (closed form)."""
        return gp_variance(self.gp, a)

    # -- warm start -----------------------------------------------------------
    @staticmethod
    def _shift(vec, shapes):
        out, k = [], 0
        for rows, cols in shapes:
            n = rows * cols
            block = np.asarray(vec[k:k + n]).reshape(cols, rows).T  # casadi vec() is column-major
            if n:
                block = np.vstack([block[1:], block[-1:]])
            out.append(block.T.reshape(-1))
            k += n
        return np.concatenate(out) if out else np.zeros(0)

    def reset(self, batch=1):
        """Start ``batch`` new rollouts (no warm start carried over)."""
        self.batch = int(batch)
        self._prevs = [None] * self.batch
        self._last = [None] * self.batch
        self.plan = None
        self.chance = None
        self.effective = None
        self._start.reset(self.batch)

    @property
    def _prev(self):
        return self._prevs[0]

    @_prev.setter
    def _prev(self, value):
        self._prevs[0] = value

    def plan_variance(self, m, x0):
        """``Sigma^d`` along the plan ``x0`` (``plan`` mode), zeros for the other kinds and modes."""
        s = self.s
        if self.kind == "gp" and s.variance == "plan":
            acc_guess = np.asarray(x0)[: s.N * s.n_av].reshape(s.n_av, s.N).T
            e = np.zeros(5) if m.e_hist is None else m.e_hist
            return np.asarray(self.problem.variance(acc_guess, m.v_av, m.p_av, m.p_h, m.vh_hist, m.vl_hist, e)).ravel()
        return np.zeros(s.N)

    def chance_of(self, m, measured, var_plan):
        """``(margin, shift)`` of the correlated chance constraint at the (prediction-ready) measurement ``m``
        with the sensor's HV velocities ``measured`` (5,); ``None`` for the independent form."""
        s = self.s
        if self.kind != "gp" or not s.correlated:
            return None
        z_now = None
        if s.residual_measured:
            vh, vl = m.vh_hist, m.vl_hist
            if s.prediction_start == "arx":
                model = vh[0]
            else:
                model = self._start.one_step(np.asarray(vh), np.asarray(vl), m.e_hist)
            mean, var = self.gp.predict([[vh[1], vl[0]]])
            sd = chance.stage_sd(var[0], self.gp.noise, s.deviation_noise)
            z_now = (measured[0] - model - mean[0]) / max(sd, 1e-9)
        return chance.margins(var_plan, self.gp.noise, s, z_now)

    def solve(self, m):
        """One step of every rollout of the batch (:class:`Measurements`), or of one :class:`Measurement`.

        Returns ``(acc, info)``: for a batch, ``acc`` (B, n_av) and ``info`` a dict of arrays (B,)
        (the keys of :meth:`pipeline.mpc.qp.QPController.solve`); for one measurement ``acc`` (n_av,)
        and a dict of numbers.
        """
        single = isinstance(m, Measurement)
        if single:
            m = Measurements.stack([m])
        if len(m) != self.batch:
            raise ValueError(f"{len(m)} measurements for a batch of {self.batch}; call reset({len(m)}) first")
        m = self._start.prepare(m)      # the controller's own ARX states, the measured spacing errors
        self.effective = m
        out, plans, chances = [], [], []
        for b in range(len(m)):
            out.append(self._solve_one(m.row(b), b, m.measured[b]))
            plans.append(self._last_x0)
            chances.append(self._last_chance)
        self.plan = np.array(plans)
        self.chance = None if chances[0] is None else tuple(np.array([c[i] for c in chances]) for i in range(2))
        if single:
            return out[0]
        info = {k: np.array([o[1][k] for o in out]) for k in out[0][1]}
        return np.array([o[0] for o in out]), info

    def _solve_one(self, m, b, measured):
        prev = self._prevs[b]
        if prev is None:
            x0 = np.zeros(self.nx)
            lam_x0, lam_g0 = np.zeros(self.nx), np.zeros(self.ng)
        else:
            x0 = self._shift(prev["x"], self.problem.x_shapes)
            lam_x0 = self._shift(prev["lam_x"], self.problem.x_shapes)
            lam_g0 = self._shift(prev["lam_g"], self.problem.g_shapes)
        var_plan = self.plan_variance(m, x0)
        ch = self.chance_of(m, measured, var_plan)
        self._last_x0, self._last_chance = x0, ch
        sol, stats, fallback = self._nlp_solve(m, x0, lam_x0, lam_g0, var_plan, ch)
        x = np.asarray(sol["x"]).ravel()
        self._prevs[b] = {"x": x, "lam_x": np.asarray(sol["lam_x"]).ravel(), "lam_g": np.asarray(sol["lam_g"]).ravel()}
        self._last[b] = (m, x, var_plan, ch)
        s = self.s
        N, na = s.N, s.n_av
        acc = x[: N * na].reshape(na, N).T
        slack = x[N * na:]
        traj = self.problem.trajectories(x, parameters(m, var_plan, ch))
        info = {
            "status": stats["return_status"], "success": bool(stats["success"]),
            "iterations": int(stats.get("iter_count", -1)), "fallback": fallback,
            "slack_sum": float(np.sum(slack)), "slack_max": float(np.max(slack)) if slack.size else 0.0,
            "margin_1": float(np.asarray(traj[2]).ravel()[0]),
        }
        return acc[0].copy(), info

    def predict_hv(self):
        """The HV position the last step predicts at stages 1..N and its standard deviation, each (B, N)."""
        s = self.s
        mus, sds = [], []
        for m, x, var_plan, ch in self._last:
            mus.append(np.asarray(self.problem.trajectories(x, parameters(m, var_plan, ch))[1]).ravel())
            if self.kind != "gp":
                sds.append(np.zeros(s.N))
            elif ch is not None:          # the variance does not depend on the measured deviation
                sds.append(np.sqrt(chance.moments(var_plan, self.gp.noise, s, 0.0)[0]))
            else:
                gw = np.ones(s.N)
                gw[0] = 0.0 if s.prediction_start == "measured" else 1.0
                sds.append(np.sqrt(s.T**2 * np.cumsum(gw * var_plan)))
        return np.array(mus), np.array(sds)

    def solve_from(self, m, x0, var_plan=None, chance_mv=None):
        """Solve at the prediction-ready measurement ``m`` (as the controller's prediction uses it) from the start
        ``x0`` with the plan variance ``var_plan`` (default: along ``x0``) and, for a correlated chance
        constraint, its ``(margin, shift)``; ``(x, success)``.  Leaves the rollouts' warm starts alone.
        ``x0`` may hold the accelerations only (slacks start at zero)."""
        x0 = np.concatenate([np.asarray(x0, dtype=float), np.zeros(self.nx - len(x0))])
        var_plan = self.plan_variance(m, x0) if var_plan is None else np.asarray(var_plan, dtype=float)
        if chance_mv is None and self.kind == "gp" and self.s.correlated:
            raise ValueError("solve_from needs the (margin, shift) of the correlated chance constraint")
        sol, stats, _ = self._nlp_solve(m, x0, np.zeros(self.nx), np.zeros(self.ng), var_plan, chance_mv)
        return np.asarray(sol["x"]).ravel(), bool(stats["success"])

    def _nlp_solve(self, m, x0, lam_x0, lam_g0, var_plan, chance_mv=None):
        s, P = self.s, self.problem
        args = dict(x0=x0, lam_x0=lam_x0, lam_g0=lam_g0, p=parameters(m, var_plan, chance_mv),
                    lbx=P.lbx, ubx=P.ubx, lbg=P.lbg, ubg=P.ubg)
        try:
            if s.solver == "sqp":
                # primal warm start only: with the shifted multipliers the SQP was seen to stop at
                # worse points than IPOPT's while reporting success (tests/test_mpc.py::
                # test_sqp_matches_ipopt); the IPOPT fallback gets the duals too
                sol = self.solver(**{**args, "lam_x0": np.zeros(self.nx), "lam_g0": np.zeros(self.ng)})
            else:
                sol = self.solver(**args)
            stats = self.solver.stats()
        except RuntimeError:
            # a failed QP is raised as an error (error_on_fail); never accept its step silently
            if s.solver != "sqp":
                raise
            sol, stats = None, {"success": False}
        fallback = False
        if not stats["success"] and s.solver == "sqp":
            # the fast SQP path failed: solve the same problem with IPOPT, warm-started primal and dual
            sol = self._fallback(**args)
            stats = self._fallback.stats()
            fallback = True
        return sol, stats, fallback
