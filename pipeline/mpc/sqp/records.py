"""The records the compiled SQP's pieces pass each other: named tuples, which numba types field by field.

One record per concept in place of its fields as positional arguments; inside compiled code its fields are
unpacked where they are read, and the arithmetic is the one of the fields passed one by one.  Notation of :mod:`pipeline.mpc.sqp.linearise` and :mod:`pipeline.mpc.qp`.
"""

from collections import namedtuple

#: The GP of eq. (21e) along the plan.  ``Zs`` (m, 2) the support points in lengthscale units, ``w`` (m,) the
#: weights times the outputscale, ``c`` the prior mean; ``RaX`` (nx, 2N) the plan's GP inputs ``ax = x @ RaX``,
#: ``Ax_hv`` (N, nx) the HV-gap rows without the GP, ``T`` the sample time, ``gw`` (N,) the stages' GP weights.
GPRows = namedtuple("GPRows", ("Zs", "w", "c", "RaX", "Ax_hv", "T", "gw"))

#: The QP of a GP-MPC step.  ``H`` (nx, nx) its Hessian, ``Ax`` (ng, nx) its rows, ``sense`` DAQP's row senses,
#: ``hv0`` and ``soft0`` the first HV-gap row and the first soft row, ``l1`` and ``l2`` the slacks' weights of
#: the exact-penalty merit, ``floor`` the least eigenvalue of a convexified Hessian.
QPData = namedtuple("QPData", ("H", "Ax", "sense", "hv0", "soft0", "l1", "l2", "floor"))

#: Where the QP's HV rows were linearised, per rollout: the GP inputs ``ax`` (B, 2N), the mean's gradient
#: ``grad`` (B, 2N) and Hessian ``hess`` (B, N, 2, 2) there, and ``curved`` (B,): the QP's Hessian had the
#: mean's curvature.  Written in place as the SQP goes.
Linearisation = namedtuple("Linearisation", ("ax", "grad", "hess", "curved"))

#: Each rollout's place in a GP-MPC step (arrays indexed by rollout, :mod:`pipeline.mpc.sqp.fused`): ``stage``
#: 0 (first QP to solve), 1 (iterating), 3 (finished); ``ok`` every QP succeeded; ``done`` the step is solved;
#: ``mu`` (B, N) the HV rows' multipliers; ``curved`` the QP's Hessian had the mean's curvature; ``full`` the
#: last step was the QP's own solution; ``phi_at`` the merit at ``x`` (NaN: not known); ``rollouts`` their order.
Rollouts = namedtuple("Rollouts", ("stage", "ok", "done", "mu", "curved", "full", "phi_at", "rollouts"))

#: The first QP's linearisation and chance constraint: ``shift`` the previous plan's indices shifted one stage,
#: the GP's variance terms ``A2`` and ``prior``, the quantile ``z``, ``dd = delta + delta_ext`` and ``std``: the
#: published code's tightening (a sum of standard deviations).
FirstQP = namedtuple("FirstQP", ("shift", "A2", "prior", "z", "dd", "std"))

#: The correlated chance constraint (:mod:`pipeline.mpc.chance`): ``correlated``; ``measured_z`` the measured
#: deviation conditions the margins; ``arx_start`` the prediction starts from the ARX filter; the GP's
#: lengthscales ``ls`` and the deviation's ``noise``; the margins' ``C``, ``rho_j``, ``first``, ``tail``,
#: ``rho_N`` and ``one_minus_rho``; where the HV's velocities (``vh0``) and spacing errors (``e0``) sit in the
#: prediction's start vector, and whether the human answers the gap (``spacing``).
Correlation = namedtuple("Correlation", ("correlated", "measured_z", "arx_start", "ls", "noise", "C", "rho_j", "first",
                                         "tail", "rho_N", "one_minus_rho", "vh0", "e0", "spacing"))

#: The prediction's start (:func:`pipeline.mpc.observer.prepare_vectors`): the number of AVs ``n_av``, the
#: spacing history ``e`` and observer states (updated in place), the ARX ``c``, ``b`` and spacing ``s``
#: coefficients, ``g0``, ``h``, and whether a spacing history and an observer are kept.
Start = namedtuple("Start", ("n_av", "e", "states", "c", "b", "s", "g0", "h", "spacing", "observer"))

#: The QP data's measurement terms (:func:`pipeline.mpc.sqp.fused.step_terms`): ``WmR`` the measurements'
#: weights, ``nx``, ``nfo`` (the columns of ``f`` and of the bounds' offsets), the bounds ``lo0``, ``hi0``.
Terms = namedtuple("Terms", ("WmR", "nx", "nfo", "lo0", "hi0"))

#: A step's buffers: ``f``, the bounds' offsets ``offs``, the GP inputs' measurement terms ``aM``, DAQP's
#: ``lo``, ``hi`` (B, ...), overwritten by every step.
Buffers = namedtuple("Buffers", ("f", "offs", "aM", "lo", "hi"))

#: A GP-MPC step's buffers: the QPs' rows ``A`` (B, ng, nx), the latent variance ``var_d``, the ``margin`` and
#: ``base`` of the HV rows, a correlated chance constraint's ``shift`` and measured deviation ``z_now``.
GPBuffers = namedtuple("GPBuffers", ("A", "var_d", "margin", "base", "shift", "z_now"))

#: The constants of a nominal or CSM step, built once per batch: the prediction's :data:`Start` and
#: :data:`Terms`, the QP's ``H``, ``Ax`` (and ``A3 = Ax[None]``), ``sense``, ``soft0``, the first controls'
#: indices ``controls`` and the problem's ``margin``.
PlainStep = namedtuple("PlainStep", ("start", "terms", "H", "Ax", "A3", "sense", "soft0", "controls", "margin"))

#: The constants of a GP-MPC step, built once per batch: :data:`Start`, :data:`Terms`, :data:`GPRows`,
#: :data:`QPData`, :data:`FirstQP`, :data:`Correlation`, the first controls' indices ``controls``, and the SQP's
#: ``max_iter``, ``tol``, ``tol_r`` (the stationarity test) and ``halvings`` (of the line search).
GPStep = namedtuple("GPStep", ("start", "terms", "gp", "prob", "first", "corr", "controls", "max_iter", "tol", "tol_r",
                               "halvings"))
