"""The GP-MPC's SQP around DAQP, compiled (numba): one module per concept.

* :mod:`~pipeline.mpc.sqp.linearise`: eq. (21e) linearised at a plan, the QP's HV-gap rows;
* :mod:`~pipeline.mpc.sqp.kkt`: does a QP's solution solve the nonlinear step;
* :mod:`~pipeline.mpc.sqp.convexify`: the Lagrangian's curvature, positive definite where it is not;
* :mod:`~pipeline.mpc.sqp.merit`: the line search on the exact-penalty merit function;
* :mod:`~pipeline.mpc.sqp.iteration`: one iteration up to its QPs, from the pieces above;
* :mod:`~pipeline.mpc.sqp.fused`: a whole controller step in one compiled call;
* :mod:`~pipeline.mpc.sqp.records`: the records they pass each other (the GP along the plan, the QP, a step's
  constants), named tuples in place of positional arguments.

:class:`pipeline.mpc.qp.QPController` runs them from Python (its ``daqp.Model`` path) or through ``fused``.

References
----------
J. Nocedal, S. J. Wright, *Numerical Optimization*, 2nd ed., Springer, 2006, ch. 18 (sequential quadratic
programming: the QP subproblem, merit functions and line search, the Lagrangian's Hessian).
"""
