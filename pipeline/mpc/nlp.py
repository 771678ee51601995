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

Decision variables: the AV accelerations ``acc[i, n]`` (i = 0..N-1) and
non-negative slacks on the safety constraints; AV states are eliminated with
eq. (21b)-(21c), the HV prediction is eq. (21d) (ARX, :meth:`ARX.step`),
(21e) (GP mean correction of the position) and (21f) (position variance).
The safety constraints (21g), (21h) / (22c) are soft: ``gap + s >= margin``
with an exact L1 penalty ``rho * s`` (plus a small quadratic term), so every
step returns a control.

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
from pipeline.mpc.gp_casadi import gp_mean, gp_variance
from pipeline.hv.arx import recursion
from pipeline.hv.spacing import error as spacing_error
from pipeline.mpc.observer import PredictionStart
from pipeline.mpc.measurement import Measurement, Measurements  # noqa: F401  (Measurement: re-exported)
from pipeline.mpc.settings import KINDS, Settings, tightening  # noqa: F401  (Settings: re-exported)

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

    # -- problem ------------------------------------------------------------
    def _build(self):
        s = self.s
        N, na, T = s.N, s.n_av, s.T
        S = self.SYM
        acc = S.sym("acc", N, na)
        s_av = S.sym("s_av", N, max(na - 1, 0))
        s_hv = S.sym("s_hv", N, 1)
        v0 = S.sym("v0", na)
        p0 = S.sym("p0", na)
        ph0 = S.sym("ph0")
        vh_hist = S.sym("vh_hist", 5)      # v^H_k, ..., v^H_{k-4}
        vl_hist = S.sym("vl_hist", 4)      # v^{Na}_{k-1}, ..., v^{Na}_{k-4}
        v_ref = S.sym("v_ref", N)
        e_hist = S.sym("e_hist", 5)        # spacing errors e_k, ..., e_{k-4} (a prediction that answers the gap)
        var_plan = S.sym("var_plan", N)    # Sigma^d along the shifted plan ("plan" mode)
        chance_p = S.sym("chance", 2 * N)  # margin and mean shift of a correlated chance constraint (pipeline.mpc.chance)

        # AVs, eq. (21b)-(21c): v[i], p[i] for i = 0..N
        v = [v0]
        p = [p0]
        for i in range(N):
            p.append(p[i] + T * v[i])
            v.append(v[i] + T * acc[i, :].T)
        vl = [v[i][na - 1] for i in range(N + 1)]  # last AV, the vehicle ahead of the human
        vl_past = [vl_hist[j] for j in range(4)]    # index -1..-4

        def vl_at(i):
            return vl[i] if i >= 0 else vl_past[-i - 1]

        cost = 0
        for i in range(1, N + 1):
            cost += s.Q1 * (v[i][0] - v_ref[i - 1]) ** 2
            for n in range(1, na):
                cost += s.Q2 * (v[i][n] - v[i][n - 1]) ** 2
        cost += s.R * ca.sumsqr(acc)
        for i in range(N):       # change terms (off in eq. 21a; the published nominal script has them)
            cost += s.vel_change * ca.sumsqr(v[i + 1] - v[i])
            if i < N - 1:
                cost += s.acc_change * ca.sumsqr(acc[i + 1, :] - acc[i, :])
        slacks = ca.vertcat(ca.vec(s_av), ca.vec(s_hv))
        cost += s.slack_l1 * ca.sum1(slacks) + s.slack_l2 * ca.sumsqr(slacks)

        # HV prediction
        if self.kind == "csm":   # eq. (22a)-(22b)
            mu = [ph0]
            for i in range(N):
                mu.append(mu[i] + T * vl[i])
            margin = [s.delta for _ in range(N)]
            self._var_fn = None
        else:                    # eq. (21d)-(21f)
            vh = {0: vh_hist[0], -1: vh_hist[1], -2: vh_hist[2], -3: vh_hist[3], -4: vh_hist[4]}
            if self.spacing is None:
                for i in range(1, N + 1):
                    vh[i] = self.arx.step([vh[i - j] for j in range(1, 5)], [vl_at(i - j) for j in range(1, 5)])
            else:   # the nominal position of stage i gives its spacing error (pipeline.mpc.condense)
                sp, c, b = self.spacing, self.arx.c, self.arx.b
                e = {-j: e_hist[j] for j in range(4)}
                pos = ph0
                for i in range(1, N + 1):
                    vh[i] = recursion(c, b, [vh[i - j] for j in range(1, 5)], [vl_at(i - j) for j in range(1, 5)],
                                      sp.s, [e[i - j] for j in range(1, 5)])
                    pos = pos + T * vh[i - 1]
                    e[i] = spacing_error(p[i][na - 1] - pos, vh[i], sp.g0, sp.h)
            mu, var = [ph0], [0]
            var_terms = []
            for i in range(N):
                a_prev = ca.vertcat(vh[i - 1], vl_at(i - 1))
                step = mu[i] + T * vh[i]
                # the measured start already holds stage 0's correction (and its deviation)
                gw = 0.0 if (i == 0 and s.prediction_start == "measured") else 1.0
                if self.kind == "gp":
                    step = step + gw * T * self.gp_mean(a_prev)
                    var_d = self.gp_variance(a_prev)
                    sd = var_d if s.variance == "symbolic" else var_plan[i]
                    var_terms.append(var_d)
                    var.append(var[i] + gw * T**2 * (ca.sqrt(sd + 1e-12) if s.tightening == "std" else sd))
                    if s.correlated:   # the mean shift of the position is cumulative: add its increment
                        step = step + chance_p[N + i] - (chance_p[N + i - 1] if i > 0 else 0)
                mu.append(step)
            if self.kind == "gp":
                if s.correlated:      # the margins of pipeline.mpc.chance, computed along the plan
                    margin = [chance_p[i] for i in range(N)]
                else:
                    margin = [s.delta + s.delta_ext + tightening(s.p_def, var[i] + 1e-12, sqrt=ca.sqrt)
                              for i in range(1, N + 1)]
                # Sigma^d along a given plan, for "plan" mode and for reporting
                self._var_fn = ca.Function("var_d", [acc, v0, p0, ph0, vh_hist, vl_hist, e_hist],
                                           [ca.vertcat(*var_terms)])
            else:
                margin = [s.delta for _ in range(N)]
                self._var_fn = None
            self._vh_pred = ca.vertcat(*[vh[i] for i in range(1, N + 1)])

        # constraints, stage-major blocks: velocity bounds (N x na), AV gaps (N x na-1), HV gap (N x 1)
        g_v, g_av, g_hv = [], [], []
        for i in range(1, N + 1):
            g_v.append(v[i].T)
            if na > 1:
                g_av.append(ca.horzcat(*[p[i][n - 1] - p[i][n] + s_av[i - 1, n - 1] - s.delta for n in range(1, na)]))
            g_hv.append(p[i][na - 1] - mu[i] + s_hv[i - 1] - margin[i - 1])
        blocks = [ca.vertcat(*g_v)]
        if na > 1:
            blocks.append(ca.vertcat(*g_av))
        blocks.append(ca.vertcat(*g_hv))
        g = ca.vertcat(*[ca.vec(b) for b in blocks])
        self._g_shapes = [(N, na)] + ([(N, na - 1)] if na > 1 else []) + [(N, 1)]
        self._x_shapes = [(N, na), (N, max(na - 1, 0)), (N, 1)]
        x = ca.vertcat(ca.vec(acc), ca.vec(s_av), ca.vec(s_hv))
        P = ca.vertcat(v0, p0, ph0, vh_hist, vl_hist, v_ref, e_hist, var_plan, chance_p)
        n_g_v = N * na
        self.lbg = np.concatenate([np.full(n_g_v, s.v_min), np.zeros(g.shape[0] - n_g_v)])
        self.ubg = np.concatenate([np.full(n_g_v, s.v_max), np.full(g.shape[0] - n_g_v, np.inf)])
        n_acc = N * na
        self.lbx = np.concatenate([np.full(n_acc, s.acc_min), np.zeros(x.shape[0] - n_acc)])
        self.ubx = np.concatenate([np.full(n_acc, s.acc_max), np.full(x.shape[0] - n_acc, np.inf)])
        if s.hard_gaps:   # no slack where the accelerations can move the gap: every stage but the first
            slack_stage = np.arange(x.shape[0] - n_acc) % N
            self.ubx[n_acc:][slack_stage != 0] = 0.0
        self._nlp = {"x": x, "p": P, "f": cost, "g": g}
        self.solver = self._make_solver(s.solver)
        self._fallback = self._make_solver("ipopt") if s.solver == "sqp" else None
        self.nx, self.ng = x.shape[0], g.shape[0]
        extras = [self._vh_pred] if self.kind != "csm" else []
        self._traj = ca.Function("traj", [x, P], [ca.vertcat(*[p[i][na - 1] for i in range(1, N + 1)]),
                                                 ca.vertcat(*mu[1:]), ca.vertcat(*margin)] + extras)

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
        return ca.nlpsol(f"mpc_{self.kind}_{which}", "ipopt" if which == "ipopt" else "sqpmethod", self._nlp, opts)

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

    def _params(self, m, var_plan, chance_mv=None):
        ch = np.zeros(2 * self.s.N) if chance_mv is None else np.concatenate(chance_mv)
        e = np.zeros(5) if m.e_hist is None else m.e_hist
        return np.concatenate([m.v_av, m.p_av, [m.p_h], m.vh_hist, m.vl_hist, m.v_ref, e, var_plan, ch])

    def plan_variance(self, m, x0):
        """``Sigma^d`` along the plan ``x0`` (``plan`` mode), zeros for the other kinds and modes."""
        s = self.s
        if self.kind == "gp" and s.variance == "plan":
            acc_guess = np.asarray(x0)[: s.N * s.n_av].reshape(s.n_av, s.N).T
            e = np.zeros(5) if m.e_hist is None else m.e_hist
            return np.asarray(self._var_fn(acc_guess, m.v_av, m.p_av, m.p_h, m.vh_hist, m.vl_hist, e)).ravel()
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
            x0 = self._shift(prev["x"], self._x_shapes)
            lam_x0 = self._shift(prev["lam_x"], self._x_shapes)
            lam_g0 = self._shift(prev["lam_g"], self._g_shapes)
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
        traj = self._traj(x, self._params(m, var_plan, ch))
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
            mus.append(np.asarray(self._traj(x, self._params(m, var_plan, ch))[1]).ravel())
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
        s = self.s
        args = dict(x0=x0, lam_x0=lam_x0, lam_g0=lam_g0, p=self._params(m, var_plan, chance_mv),
                    lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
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
