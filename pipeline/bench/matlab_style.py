"""A reference formulation in the style of the paper's published MATLAB code, for benchmarking.

The GP enters through :class:`casadi.Callback` objects evaluated in numpy, with
derivatives by finite differences; IPOPT uses a limited-memory Hessian; the
solver is rebuilt at every step.  The variance is the GP *variance* (not the
standard deviation the published code adds), so both formulations solve the
same problem and their controls can be compared.
"""

import dataclasses

import casadi as ca
import numpy as np

from pipeline.mpc.nlp import Controller
from pipeline.mpc.observer import PredictionStart


class _GPCallback(ca.Callback):
    def __init__(self, name, fn):
        ca.Callback.__init__(self)
        self._fn = fn
        self.construct(name, {"enable_fd": True})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(2, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1)

    def eval(self, arg):
        a = np.asarray(arg[0]).reshape(1, 2)
        return [float(self._fn(a))]


class ReferenceController(Controller):
    """GP-MPC with Callback + finite differences + L-BFGS, rebuilt every step (slow by design)."""

    SYM = ca.MX

    def __init__(self, settings, arx, gp):
        self._mean_cb = _GPCallback("gp_mean", lambda a: gp.mean(a)[0])
        self._var_cb = _GPCallback("gp_var", lambda a: gp.predict(a)[1][0])
        super().__init__("gp", dataclasses.replace(settings, variance="symbolic", solver="ipopt"), arx=arx, gp=gp)
        self._start = PredictionStart(None, False)   # given the measurements as another controller's prediction used them

    def gp_mean(self, a):
        return self._mean_cb(a)

    def gp_variance(self, a):
        return self._var_cb(a)

    def _make_solver(self, which):
        opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                "ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": self.s.max_iter,
                "ipopt.tol": self.s.tol}
        return ca.nlpsol("mpc_reference", "ipopt", self.problem.nlp, opts)

    def _solve_one(self, m, b, measured):
        """Rebuild the whole problem and solver, then solve from a cold start."""
        self._build()
        self._prevs[b] = None
        return super()._solve_one(m, b, measured)
