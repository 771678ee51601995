"""hvplatoon: learning-based control of mixed AV/HV platoons.

The package follows the paper's chain: driver logs -> averaged traces -> delayed
second-order transfer function (eq. 1) -> Pade + ZOH ARX model (eq. 2-3) -> GP
discrepancy model (eq. 9-10) -> GP-MPC (eq. 21).  Domain code lives in
:mod:`pipeline.hv`; file formats in :mod:`pipeline.data`; one DVC stage per module
in :mod:`pipeline.stages`.
"""

__version__ = "0.1.0"
