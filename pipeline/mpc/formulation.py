"""The CasADi NLP of one MPC step: nominal, GP-MPC (eq. 21) and CSM (eq. 22), as symbols and bounds.

The formulation of :class:`pipeline.mpc.nlp.Controller` (which solves it) and of the benchmark's
reference (:mod:`pipeline.bench.matlab_style`), apart from any solver.

Decision variables: the AV accelerations ``acc[i, n]`` (i = 0..N-1) and
non-negative slacks on the safety constraints; AV states are eliminated with
eq. (21b)-(21c), the HV prediction is eq. (21d) (ARX, :meth:`ARX.step`),
(21e) (GP mean correction of the position) and (21f) (position variance).
The safety constraints (21g), (21h) / (22c) are soft: ``gap + s >= margin``
with an exact L1 penalty ``rho * s`` (plus a small quadratic term), so every
step returns a control.  The measurements enter as parameters (:func:`parameters`).
"""

from dataclasses import dataclass

import casadi as ca
import numpy as np

from pipeline.hv.arx import recursion
from pipeline.hv.spacing import error as spacing_error
from pipeline.mpc.settings import tightening


@dataclass(frozen=True)
class Formulation:
    """One controller's NLP ``min f(x; p) s.t. lbg <= g(x; p) <= ubg, lbx <= x <= ubx``.

    Attributes
    ----------
    nlp : dict
        CasADi's ``{"x", "p", "f", "g"}``.
    lbx, ubx, lbg, ubg : ndarray
        The bounds of the variables and of the constraints.
    x_shapes, g_shapes : list of (rows, cols)
        The stage-major blocks of ``x`` (accelerations, AV-gap slacks, HV-gap slacks) and of ``g``
        (velocity bounds, AV gaps, HV gap), each stored column-major, for the shifted warm start.
    trajectories : casadi.Function
        ``(x, p) -> (last AV position, HV position mean, margin[, HV velocity])`` at stages 1..N.
    variance : casadi.Function or None
        ``Sigma^d`` (eq. 21f) along a plan ``(acc, v0, p0, ph0, vh_hist, vl_hist, e_hist)``; ``gp`` only.
    """

    nlp: dict
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    x_shapes: list
    g_shapes: list
    trajectories: ca.Function
    variance: ca.Function | None

    @property
    def nx(self):
        return self.nlp["x"].shape[0]

    @property
    def ng(self):
        return self.nlp["g"].shape[0]


def parameters(m, var_plan, chance_mv=None):
    """The parameter vector ``p`` of a prediction-ready measurement ``m`` (one rollout), the plan variance and
    the ``(margin, shift)`` of a correlated chance constraint (zeros without one)."""
    ch = np.zeros(2 * len(var_plan)) if chance_mv is None else np.concatenate(chance_mv)
    e = np.zeros(5) if m.e_hist is None else m.e_hist
    return np.concatenate([m.v_av, m.p_av, [m.p_h], m.vh_hist, m.vl_hist, m.v_ref, e, var_plan, ch])


def formulate(kind, s, arx=None, spacing=None, gp_mean=None, gp_variance=None, sym=ca.SX):
    """The NLP of controller ``kind`` with settings ``s``.

    Parameters
    ----------
    kind : {"nominal", "gp", "csm"}
    s : Settings
    arx : ARX
        The HV nominal model (eq. 3); unused by ``csm``.
    spacing : DiscreteHuman, optional
        The HV answers the gap in the prediction (21d); ``None`` for ``csm``.
    gp_mean, gp_variance : callable, optional
        The GP mean (21e) and latent variance (21f) of a symbolic input ``(v^H, v^L)`` (``gp`` only).
    sym : {casadi.SX, casadi.MX}
        The symbol type (the benchmark's reference formulation uses MX).

    Returns
    -------
    Formulation
    """
    N, na, T = s.N, s.n_av, s.T
    S = sym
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
    if kind == "csm":   # eq. (22a)-(22b)
        mu = [ph0]
        for i in range(N):
            mu.append(mu[i] + T * vl[i])
        margin = [s.delta for _ in range(N)]
        var_fn = None
    else:                    # eq. (21d)-(21f)
        vh = {0: vh_hist[0], -1: vh_hist[1], -2: vh_hist[2], -3: vh_hist[3], -4: vh_hist[4]}
        if spacing is None:
            for i in range(1, N + 1):
                vh[i] = arx.step([vh[i - j] for j in range(1, 5)], [vl_at(i - j) for j in range(1, 5)])
        else:   # the nominal position of stage i gives its spacing error (pipeline.mpc.condense)
            sp, c, b = spacing, arx.c, arx.b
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
            if kind == "gp":
                step = step + gw * T * gp_mean(a_prev)
                var_d = gp_variance(a_prev)
                sd = var_d if s.variance == "symbolic" else var_plan[i]
                var_terms.append(var_d)
                var.append(var[i] + gw * T**2 * (ca.sqrt(sd + 1e-12) if s.tightening == "std" else sd))
                if s.correlated:   # the mean shift of the position is cumulative: add its increment
                    step = step + chance_p[N + i] - (chance_p[N + i - 1] if i > 0 else 0)
            mu.append(step)
        if kind == "gp":
            if s.correlated:      # the margins of pipeline.mpc.chance, computed along the plan
                margin = [chance_p[i] for i in range(N)]
            else:
                margin = [s.delta + s.delta_ext + tightening(s.p_def, var[i] + 1e-12, sqrt=ca.sqrt)
                          for i in range(1, N + 1)]
            # Sigma^d along a given plan, for "plan" mode and for reporting
            var_fn = ca.Function("var_d", [acc, v0, p0, ph0, vh_hist, vl_hist, e_hist], [ca.vertcat(*var_terms)])
        else:
            margin = [s.delta for _ in range(N)]
            var_fn = None
        vh_pred = ca.vertcat(*[vh[i] for i in range(1, N + 1)])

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
    g_shapes = [(N, na)] + ([(N, na - 1)] if na > 1 else []) + [(N, 1)]
    x_shapes = [(N, na), (N, max(na - 1, 0)), (N, 1)]
    x = ca.vertcat(ca.vec(acc), ca.vec(s_av), ca.vec(s_hv))
    P = ca.vertcat(v0, p0, ph0, vh_hist, vl_hist, v_ref, e_hist, var_plan, chance_p)
    n_g_v = N * na
    lbg = np.concatenate([np.full(n_g_v, s.v_min), np.zeros(g.shape[0] - n_g_v)])
    ubg = np.concatenate([np.full(n_g_v, s.v_max), np.full(g.shape[0] - n_g_v, np.inf)])
    n_acc = N * na
    lbx = np.concatenate([np.full(n_acc, s.acc_min), np.zeros(x.shape[0] - n_acc)])
    ubx = np.concatenate([np.full(n_acc, s.acc_max), np.full(x.shape[0] - n_acc, np.inf)])
    if s.hard_gaps:   # no slack where the accelerations can move the gap: every stage but the first
        slack_stage = np.arange(x.shape[0] - n_acc) % N
        ubx[n_acc:][slack_stage != 0] = 0.0
    extras = [vh_pred] if kind != "csm" else []
    traj = ca.Function("traj", [x, P], [ca.vertcat(*[p[i][na - 1] for i in range(1, N + 1)]),
                                        ca.vertcat(*mu[1:]), ca.vertcat(*margin)] + extras)
    return Formulation(nlp={"x": x, "p": P, "f": cost, "g": g}, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg,
                       x_shapes=x_shapes, g_shapes=g_shapes, trajectories=traj, variance=var_fn)
