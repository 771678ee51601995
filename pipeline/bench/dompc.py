"""The nominal MPC (eq. 21 without the GP) written with do-mpc, for the benchmark only (``pip install do-mpc``).

The same problem as :class:`pipeline.mpc.condense.Problem` for ``nominal``: a
discrete-time do-mpc model whose states are the AV velocities and positions,
the ARX's four HV velocities and three past last-AV velocities (eq. 21d) and
the HV position; inputs are the accelerations and the slacks of the soft gap
constraints, with the slack penalty ``l1 s + l2 s^2`` in the stage cost (do-mpc's
own soft constraints have a linear penalty only).  The gap constraints are
written on the next state, so they bind at stages 1..N as in the other
formulations.  do-mpc solves it with IPOPT and warm-starts each step from the
previous solution.
"""

import warnings

import casadi as ca
import numpy as np

with warnings.catch_warnings():      # do-mpc announces the optional features it was installed without
    warnings.simplefilter("ignore", UserWarning)
    import do_mpc


class DoMPCNominal:
    """Nominal MPC in do-mpc with the settings ``s`` and the HV model ``arx``; :meth:`solve` gives the first control."""

    def __init__(self, s, arx):
        na, T = s.n_av, s.T
        model = do_mpc.model.Model("discrete", "SX")
        v = model.set_variable("_x", "v", (na, 1))
        p = model.set_variable("_x", "p", (na, 1))
        vh = model.set_variable("_x", "vh", (4, 1))     # v^H_i, ..., v^H_{i-3}
        vl = model.set_variable("_x", "vl", (3, 1))     # v^{Na}_{i-1}, ..., v^{Na}_{i-3}
        mu = model.set_variable("_x", "mu")
        acc = model.set_variable("_u", "acc", (na, 1))
        s_av = model.set_variable("_u", "s_av", (max(na - 1, 1), 1))
        s_hv = model.set_variable("_u", "s_hv")
        vref = model.set_variable("_tvp", "vref")
        model.set_rhs("v", v + T * acc)
        model.set_rhs("p", p + T * v)
        vh_next = arx.step([vh[0], vh[1], vh[2], vh[3]], [v[na - 1], vl[0], vl[1], vl[2]])
        model.set_rhs("vh", ca.vertcat(vh_next, vh[0], vh[1], vh[2]))
        model.set_rhs("vl", ca.vertcat(v[na - 1], vl[0], vl[1]))
        model.set_rhs("mu", mu + T * vh[0])
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = s.N
        mpc.settings.t_step = T
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0, "ipopt.tol": s.tol,
                                    "ipopt.max_iter": s.max_iter}
        track = s.Q1 * (v[0] - vref) ** 2 + sum(s.Q2 * (v[n] - v[n - 1]) ** 2 for n in range(1, na))
        slack = ca.vertcat(s_av, s_hv)
        mpc.set_objective(mterm=track, lterm=track + s.R * ca.sumsqr(acc) + s.slack_l1 * ca.sum1(slack)
                          + s.slack_l2 * ca.sumsqr(slack))
        mpc.set_rterm(acc=0.0)
        mpc.bounds["lower", "_u", "acc"] = s.acc_min
        mpc.bounds["upper", "_u", "acc"] = s.acc_max
        mpc.bounds["lower", "_u", "s_av"] = 0.0
        mpc.bounds["lower", "_u", "s_hv"] = 0.0
        mpc.bounds["lower", "_x", "v"] = s.v_min
        mpc.bounds["upper", "_x", "v"] = s.v_max
        p_next, mu_next = p + T * v, mu + T * vh[0]
        for n in range(1, na):      # gap >= Delta at the next state: stages 1..N
            mpc.set_nl_cons(f"gap_av{n}", s.delta - (p_next[n - 1] - p_next[n]) - s_av[n - 1], ub=0.0)
        mpc.set_nl_cons("gap_hv", s.delta - (p_next[na - 1] - mu_next) - s_hv, ub=0.0)
        self._ref = 0.0
        tvp = mpc.get_tvp_template()

        def tvp_fun(t):
            for k in range(s.N + 1):
                tvp["_tvp", k, "vref"] = self._ref
            return tvp

        mpc.set_tvp_fun(tvp_fun)
        with warnings.catch_warnings():  # do-mpc applies numpy functions to casadi values (casadi's FutureWarning)
            warnings.simplefilter("ignore", FutureWarning)
            mpc.setup()
        self.mpc, self.n_av, self._started = mpc, na, False

    def solve(self, m):
        """First control (accelerations) at the :class:`Measurement` ``m``."""
        x0 = np.concatenate([m.v_av, m.p_av, m.vh_hist[:4], m.vl_hist[:3], [m.p_h]]).reshape(-1, 1)
        self._ref = float(m.v_ref[0])
        if not self._started:
            self.mpc.x0 = x0
            self.mpc.set_initial_guess()
            self._started = True
        u = self.mpc.make_step(x0)
        return np.asarray(u).ravel()[: self.n_av]
