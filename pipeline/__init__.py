"""hvplatoon: learning-based control of mixed AV/HV platoons.

The package follows the paper's chain: driver logs (:mod:`pipeline.data`) -> the
delayed second-order transfer function (eq. 1) and its ARX model (eq. 2-3,
:mod:`pipeline.hv`) -> the GP discrepancy model (eq. 9-10, :mod:`pipeline.gp`) ->
the MPC controllers and the closed loop (eq. 12-22, :mod:`pipeline.mpc`) -> the
Monte-Carlo safety study (:mod:`pipeline.montecarlo`).  The paper's own numbers are
:mod:`pipeline.paper`.  The domain packages do no file I/O; :mod:`pipeline.study`
turns params and model files into their inputs, :mod:`pipeline.stages` holds one
module per DVC stage, :mod:`pipeline.commands` the tools that are not stages,
:mod:`pipeline.tracking` MLflow, :mod:`pipeline.report` the generated reports,
:mod:`pipeline.bench` the benchmarks and :mod:`pipeline.common` small helpers.
"""

__version__ = "0.1.0"
