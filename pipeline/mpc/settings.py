"""Controller settings, the controller kinds and the chance-constraint margin (no solver imports)."""

from dataclasses import dataclass

import numpy as np

from pipeline import paper

KINDS = ("nominal", "gp", "csm")
SOLVERS = ("qp", "sqp", "ipopt")


@dataclass(frozen=True)
class Settings:
    """Controller settings (paper Sec. 4.1 defaults; params.yaml ``mpc``).

    ``solver``: ``qp`` (default) solves each step as a condensed QP with DAQP
    (:mod:`pipeline.mpc.qp`; the GP-MPC's GP mean linearised along the plan, an SQP of
    ``qp_max_iter`` QPs at most that stops when a QP's solution passes the KKT test of
    :mod:`pipeline.mpc.sqp.kkt` to ``qp_tol``; ``qp_max_iter = 1`` is a real-time iteration); ``sqp`` and
    ``ipopt`` are the CasADi references (:mod:`pipeline.mpc.nlp`).
    """

    T: float = paper.T
    N: int = paper.N
    Q1: float = paper.Q1
    Q2: float = paper.Q2
    R: float = paper.R
    acc_min: float = paper.ACC_MIN
    acc_max: float = paper.ACC_MAX
    v_min: float = paper.V_MIN
    v_max: float = paper.V_MAX
    p_def: float = paper.P_DEF
    delta: float = 20.0
    delta_ext: float = 0.0
    n_av: int = 2
    slack_l1: float = 1.0e4
    slack_l2: float = 1.0e2
    variance: str = "plan"
    max_iter: int = 200
    tol: float = 1.0e-8
    solver: str = "qp"         # qp (condensed QP + DAQP) | sqp (sqpmethod + a QP solver, IPOPT fallback) | ipopt
    sqp_max_iter: int = 20     # SQP iterations before handing the step to IPOPT
    qpsol: str = "daqp"        # QP solver of the SQP path (CasADi conic plugin: daqp, qpoases, qrqp, osqp)
    jit: bool = False          # compile the NLP functions to C (needs a C compiler)
    qp_max_iter: int = 20      # qp: QPs per GP-MPC step at most (1 = real-time iteration)
    qp_tol: float = 1.0e-9     # qp: KKT tolerance of the GP-MPC step
    vel_change: float = 0.0    # weight of (v_{n,i+1} - v_{n,i})^2, every AV, i = 0..N-1 (not in eq. 21a)
    acc_change: float = 0.0    # weight of (acc_{n,i+1} - acc_{n,i})^2, every AV, i = 0..N-2 (not in eq. 21a)
    hard_gaps: bool = False    # the safety constraints (21g, 21h, 22c) hard from the second stage on (the first
                               # stage's gaps follow from the measured state alone: they stay soft)
    tightening: str = "variance"   # variance: (21f) sums T^2 Sigma^d | std: T^2 sqrt(Sigma^d) (the published code)
    prediction_start: str = "arx"  # (21d) starts from: arx, the controller's own ARX filter of the last AV
                                   # (pipeline/mpc/observer.py) | measured, the HV velocities a sensor measures
    residual_rho: float = 0.0      # AR(1) coefficient of the HV's standardised deviation (0: independent, eq. 15d)
    residual_measured: bool = False    # condition the horizon on the deviation measured at this step
    deviation_noise: bool = False      # the deviation's variance includes the GP's observation noise
    residual_tail: bool = False        # the last stage's gap also holds the closure the measured deviation is
                                       # still expected to cause after the horizon (pipeline/mpc/chance.py)

    def __post_init__(self):
        if self.solver not in SOLVERS:
            raise ValueError(f"settings.solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        if self.variance not in ("symbolic", "plan"):
            raise ValueError("settings.variance must be 'symbolic' or 'plan'")
        if self.solver == "qp" and self.variance != "plan":
            raise ValueError("variance 'symbolic' makes the step a nonlinear program: use solver sqp or ipopt with it")
        if self.qp_max_iter < 1:
            raise ValueError("settings.qp_max_iter must be at least 1")
        if self.prediction_start not in ("arx", "measured"):
            raise ValueError(f"settings.prediction_start must be 'arx' or 'measured', got {self.prediction_start!r}")
        if not -1.0 < self.residual_rho < 1.0:
            raise ValueError(f"settings.residual_rho must be in (-1, 1), got {self.residual_rho}")
        if self.correlated and (self.variance != "plan" or self.tightening != "variance"):
            raise ValueError("the correlated chance constraint (residual_rho, residual_measured, deviation_noise) "
                             "needs variance 'plan' and tightening 'variance'")
        if self.residual_tail and not self.residual_measured:
            raise ValueError("settings.residual_tail needs residual_measured: the tail is the measured deviation's")
        if self.tightening not in ("variance", "std"):
            raise ValueError(f"settings.tightening must be 'variance' or 'std', got {self.tightening!r}")
        if self.vel_change < 0 or self.acc_change < 0:
            raise ValueError("settings.vel_change and acc_change are weights: >= 0")

    @property
    def correlated(self):
        """The chance constraint of :mod:`pipeline.mpc.chance` instead of eq. (15d)/(21f)'s independent sum."""
        return self.residual_rho != 0.0 or self.residual_measured or self.deviation_noise


def tightening(p_def, variance, sqrt=np.sqrt):
    """The chance-constraint margin of eq. (20)/(21h): ``phi^-1(p_def) sqrt(Sigma)``.

    ``sqrt`` is ``numpy.sqrt`` for numbers and ``casadi.sqrt`` inside the CasADi controller.
    """
    from scipy.stats import norm   # here: scipy.stats takes seconds to import, and most importers never call this

    return float(norm.ppf(p_def)) * sqrt(variance)
