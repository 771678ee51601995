"""Closed-loop control of the mixed platoon (paper Sec. 3-4, eq. 12-22).

:mod:`~pipeline.mpc.settings` the controller settings, :mod:`~pipeline.mpc.chance` the
chance constraint (21h), :mod:`~pipeline.mpc.condense` the MPC as a QP,
:mod:`~pipeline.mpc.qp` its DAQP controller, :mod:`~pipeline.mpc.nlp` the CasADi
reference controller, :mod:`~pipeline.mpc.plant` the plant (eq. 12-13),
:mod:`~pipeline.mpc.engine` the closed loop and :mod:`~pipeline.mpc.loop_metrics`
what a loop achieved.
"""
