"""GP discrepancy models of the HV (paper Sec. 2.2-2.3, eq. 4-10).

:mod:`~pipeline.gp.discrepancy` builds the eq. (10) datasets, :mod:`~pipeline.gp.models`
holds the gpytorch models, :mod:`~pipeline.gp.train` fits them, and
:mod:`~pipeline.gp.portable` is the torch-free predictor the MPC and the plant use.
"""
