"""The MPC step condensed to a QP: the states eliminated, every horizon quantity affine in the controls.

The AV dynamics (21b)-(21c) and the ARX prediction (21d) are linear, so after
eliminating the states every quantity of the horizon is an affine function of

* the decision variables ``x``: the AV accelerations ``acc[i, n]``, stored AV by
  AV (``x[n N + i]``, the order of :class:`pipeline.mpc.nlp.Controller`), and
* the measurement ``m = [v_av, p_av, p_h, vh_hist, vl_hist, v_ref]``
  (:meth:`Measurements.vector`), followed, for a prediction that answers the gap, by the measured
  spacing errors ``e_k..e_{k-4}`` and a constant 1 (:meth:`Measurements.with_spacing`).

With a spacing model (:mod:`pipeline.hv.spacing`) the HV prediction (21d) is eq. (3) with its
exogenous spacing input: stage ``i``'s spacing error is ``p^{N_a}_i - mu_i - g_0 - h v^H_i`` with
the nominal predicted position and velocity (the GP's mean corrects the position, (21e), as in
the velocity-only prediction, but is not fed back through the spacing response), which keeps the
prediction affine in the controls.

The controller that solves it (DAQP, and the SQP of the GP-MPC) is :mod:`pipeline.mpc.qp`.
"""

import numpy as np

from pipeline.hv.arx import recursion
from pipeline.hv.spacing import error as spacing_error
from pipeline.mpc.settings import KINDS

SOFT = 8   # DAQP's constraint sense of a soft constraint


class Problem:
    """The condensed QP data of one controller, built once.

    Parameters
    ----------
    kind : {"nominal", "gp", "csm"}
    s : Settings
    arx : ARX, optional
        The HV model of (21d); unused by ``csm``.
    lengthscale : pair of float
        The GP's lengthscales (the units of ``Ra``).
    spacing : DiscreteHuman, optional
        A human who answers the gap: (21d) takes the spacing input (module doc); unused by ``csm``.

    Attributes
    ----------
    H : ndarray (nx, nx)
        Hessian of ``0.5 x^T H x + f^T x``; ``f = F m`` with ``F`` (nx, nm).
    Ax, Am : ndarray (ng, nx), (ng, nm)
        Constraint rows (velocities, AV gaps, HV gap): ``lb - Am m <= Ax x <= ub - Am m``.
    lo0, hi0, Wm : ndarray
        DAQP's bound vectors (``nx`` simple bounds, then the ``ng`` rows) at ``m = 0``, and
        the map ``Wm`` with ``m @ Wm = [f, offsets of every bound]``.
    sense : ndarray (nx + ng,)
        DAQP senses: the gap rows soft.
    hv : slice
        The HV-gap rows (21g)/(21h)/(22c) among the ``ng``, one per stage i = 1..N.
    Ra : ndarray (nx + nm, 2 N)
        The GP inputs ``a_j = (v^H_{j-1}, v^{N_a}_{j-1})`` of stages j = 0..N-1 (eq. 21e-f),
        ``[x, m] @ Ra``, in the GP's lengthscale units when a GP is given (see ``QPController``).
    """

    def __init__(self, kind, s, arx=None, lengthscale=(1.0, 1.0), spacing=None):
        if kind not in KINDS:
            raise ValueError(f"unknown controller {kind!r}; use one of {', '.join(KINDS)}")
        if kind != "csm" and arx is None:
            raise ValueError(f"the {kind} controller needs the HV's ARX model")
        N, na, T = s.N, s.n_av, s.T
        self.kind, self.s = kind, s
        nx = N * na
        off = {"v0": 0, "p0": na, "ph0": 2 * na, "vh": 2 * na + 1, "vl": 2 * na + 6, "vref": 2 * na + 10}
        nm = 2 * na + 10 + N
        self.spacing = spacing if kind != "csm" else None
        if self.spacing is not None:
            off.update(e=nm, one=nm + 5)
            nm += 6
        E = np.eye(nx + nm)

        def acc(n, i):
            return E[n * N + i]

        def meas(name, j=0):
            return E[nx + off[name] + j]

        # AVs, eq. (21b)-(21c): v[i][n], p[i][n] for i = 0..N
        v = [[meas("v0", n) for n in range(na)]]
        p = [[meas("p0", n) for n in range(na)]]
        for i in range(N):
            p.append([p[i][n] + T * v[i][n] for n in range(na)])
            v.append([v[i][n] + T * acc(n, i) for n in range(na)])

        def vl(i):   # the last AV, the vehicle ahead of the human; i < 0: measured history
            return v[i][na - 1] if i >= 0 else meas("vl", -i - 1)

        # HV, eq. (21d), and its position (21e)/(22a) without the GP term
        vh = {-j: meas("vh", j) for j in range(5)}
        mu = [meas("ph0")]
        if self.spacing is not None:   # the spacing error of stage i needs the position of stage i
            sp = self.spacing
            e = {-j: meas("e", j) for j in range(4)}
            for i in range(1, N + 1):
                vh[i] = recursion(arx.c, arx.b, [vh[i - j] for j in range(1, 5)], [vl(i - j) for j in range(1, 5)],
                                  sp.s, [e[i - j] for j in range(1, 5)])
                mu.append(mu[i - 1] + T * vh[i - 1])
                e[i] = spacing_error(p[i][na - 1] - mu[i], vh[i], sp.g0 * meas("one"), sp.h)
        else:
            if kind != "csm":
                for i in range(1, N + 1):
                    vh[i] = arx.step([vh[i - j] for j in range(1, 5)], [vl(i - j) for j in range(1, 5)])
            for i in range(N):
                mu.append(mu[i] + T * (vl(i) if kind == "csm" else vh[i]))
        if kind != "csm":
            ls = np.asarray(lengthscale, dtype=float)
            self.Ra = np.ascontiguousarray(np.array([[vh[j - 1] / ls[0], vl(j - 1) / ls[1]] for j in range(N)])
                                           .reshape(2 * N, nx + nm).T)
            self.vh_rows = np.array([vh[i] for i in range(1, N + 1)])

        # cost (21a): weighted squared affine residuals; the slack penalty is DAQP's soft-constraint weight
        W = np.zeros((nx + nm, nx + nm))
        for i in range(1, N + 1):
            r = v[i][0] - meas("vref", i - 1)
            W += s.Q1 * np.outer(r, r)
            for n in range(1, na):
                r = v[i][n] - v[i][n - 1]
                W += s.Q2 * np.outer(r, r)
        for n in range(na):
            for i in range(N):
                W += s.R * np.outer(acc(n, i), acc(n, i))
                r = v[i + 1][n] - v[i][n]          # change terms (off in eq. 21a; the published nominal script has them)
                W += s.vel_change * np.outer(r, r)
                if i < N - 1:
                    r = acc(n, i + 1) - acc(n, i)
                    W += s.acc_change * np.outer(r, r)
        self.H = np.ascontiguousarray(2.0 * W[:nx, :nx])
        self.F = 2.0 * W[:nx, nx:]

        # constraints, in the CasADi controller's order: velocities (N x na), AV gaps (N x na-1), HV gap (N)
        rows, lb, ub = [], [], []
        for n in range(na):
            for i in range(1, N + 1):
                rows.append(v[i][n])
                lb.append(s.v_min)
                ub.append(s.v_max)
        for n in range(1, na):
            for i in range(1, N + 1):
                rows.append(p[i][n - 1] - p[i][n])
                lb.append(s.delta)
                ub.append(np.inf)
        for i in range(1, N + 1):
            rows.append(p[i][na - 1] - mu[i])
            lb.append(s.delta)     # the GP-MPC's margin replaces it at every step
            ub.append(np.inf)
        G = np.array(rows)
        ng = len(rows)
        self.Ax, self.Am = np.ascontiguousarray(G[:, :nx]), G[:, nx:]
        self.nx, self.nm, self.ng = nx, nm, ng
        self.hv = slice(ng - N, ng)
        # the last AV's predicted position at stages 1..N: the HV's prediction is this minus the gap rows
        PL = np.array([p[i][na - 1] for i in range(1, N + 1)])
        self.PLx, self.PLm = np.ascontiguousarray(PL[:, :nx].T), np.ascontiguousarray(PL[:, nx:].T)
        self.lo0 = np.concatenate([np.full(nx, s.acc_min), lb])
        self.hi0 = np.concatenate([np.full(nx, s.acc_max), ub])
        self.Wm = np.ascontiguousarray(np.concatenate([self.F, np.zeros((nx, nm)), self.Am]).T)   # (nm, 2 nx + ng)
        self.sense = np.zeros(nx + ng, dtype=np.int32)
        self.sense[nx + N * na:] = SOFT                   # the gap rows
        if s.hard_gaps:   # hard where the accelerations can move the gap: every stage but the first
            self.sense[nx + N * na:][np.arange(ng - N * na) % N != 0] = 0
        self.first = np.arange(na) * N                    # indices of acc[0, n] in x
        idx = np.arange(nx).reshape(na, N)                # warm start: each AV's plan one stage on, last stage repeated
        self.shift = np.concatenate([idx[:, 1:], idx[:, -1:]], axis=1).ravel()
        from scipy.stats import norm   # here, not at import (seconds): a stage that only reads settings skips it

        self.z = float(norm.ppf(s.p_def))
        # sum over the stages j < i (i = 1..N) of a per-stage quantity: q @ self.before
        self.before = np.triu(np.ones((N, N)))
        self.hvb = slice(nx + self.hv.start, nx + self.hv.stop)       # the HV rows in DAQP's bound vectors
        self.soft = slice(N * na, ng)
        self.soft_b = slice(nx + N * na, nx + ng)
        self.AsoftT = np.ascontiguousarray(self.Ax[self.soft].T)
        self.delta_margin = np.full((1, 1), s.delta)
        self.WmR = self.Wm          # m @ WmR = [f, offsets, the GP inputs' measurement terms]: one product per step
        if kind != "csm":
            self.RaX, self.RaM = np.ascontiguousarray(self.Ra[:nx]), np.ascontiguousarray(self.Ra[nx:])
            self.WmR = np.ascontiguousarray(np.concatenate([self.Wm, self.RaM], axis=1))
        self.nfo = 2 * nx + ng      # columns of f and the offsets in m @ WmR
        self.h_min = float(np.linalg.eigvalsh(self.H)[0])
