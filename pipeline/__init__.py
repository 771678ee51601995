"""hvplatoon: learning-based control of mixed AV/HV platoons.

The package follows the paper's chain: driver logs (:mod:`pipeline.data`) -> the
delayed second-order transfer function (eq. 1) and its ARX model (eq. 2-3,
:mod:`pipeline.hv`) -> the GP discrepancy model (eq. 9-10, :mod:`pipeline.gp`) ->
the MPC controllers and the closed loop (eq. 12-22, :mod:`pipeline.mpc`).  The
paper's own numbers are :mod:`pipeline.paper`.  These domain packages do no file
I/O; :mod:`pipeline.study` turns params and model files into their inputs,
:mod:`pipeline.tracking` is MLflow, :mod:`pipeline.montecarlo` the Monte-Carlo
safety study built on them, :mod:`pipeline.report` the generated reports,
:mod:`pipeline.bench` the benchmarks, :mod:`pipeline.stages` one module per DVC
stage, :mod:`pipeline.commands` the tools that are not stages,
:mod:`pipeline.devtools` the repository's own tooling and :mod:`pipeline.cli`
the command line; :mod:`pipeline.common` holds small helpers.

:data:`LAYERS` is that order, bottom first: a module imports from its own layer
and the layers below it, never from one above (``tests/test_dvc_deps.py`` checks
it, ``importlib.import_module("...")`` literals included).
"""

__version__ = "0.1.0"

#: the packages (and top-level modules) of ``pipeline``, bottom layer first
LAYERS = ("common", "paper", "data", "hv", "gp", "mpc", "study", "tracking", "montecarlo", "report", "bench",
          "stages", "commands", "devtools", "cli", "__main__")
