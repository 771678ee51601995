"""The exported GP as closed-form CasADi expressions (no Callback, exact derivatives).

Built from :class:`pipeline.gp.portable.PortableGP`, so the MPC and the numpy
reference share one set of numbers.  The variance is the latent one (see
:mod:`pipeline.gp.portable`).
"""

import casadi as ca
import numpy as np


def _kernel_vector(gp, a):
    Z = np.asarray(gp.Z, dtype=float)
    M, d = Z.shape
    inv_ls = ca.DM(1.0 / np.asarray(gp.lengthscale, dtype=float)).T  # 1 x d
    diff = (ca.repmat(ca.reshape(a, 1, d), M, 1) - ca.DM(Z)) * ca.repmat(inv_ls, M, 1)
    return gp.outputscale * ca.exp(-0.5 * ca.sum2(diff**2))  # M x 1


def gp_mean(gp, a):
    """``mu(a) = c + k(a, Z) w`` for a CasADi 2-vector ``a = (v_H, v_leader)``."""
    return gp.mean_constant + ca.dot(_kernel_vector(gp, a), ca.DM(np.asarray(gp.w, dtype=float)))


def gp_variance(gp, a):
    """Latent variance ``sigma_f^2 + j - k^T A k`` (needs ``A``; exact exports get it from ``L``)."""
    A = gp.A
    if A is None:
        Linv = np.linalg.inv(gp.L)
        A = Linv.T @ Linv
    k = _kernel_vector(gp, a)
    return gp.outputscale + gp.jitter - ca.mtimes([k.T, ca.DM(np.asarray(A, dtype=float)), k])
