"""Torch-free GP predictor shared by the evaluation, the MPC and the plant.

Every variant is reduced to the same closed form in a set of *support points*
``Z`` (the training inputs for ``exact``, the inducing points otherwise):

.. math::
    \\mu(a) = c + k(a, Z)\\, w, \\qquad
    \\Sigma(a) = \\sigma_f^2 + j - k(a, Z)\\, A\\, k(Z, a)

with the SE kernel of eq. (5), ``k(a, b) = sigma_f^2 exp(-|a - b|^2_L / 2)``.

**Variance convention.**  :meth:`PortableGP.predict` returns the variance of the
*latent* discrepancy g(a) (eq. 7b), without the observation noise; add
:attr:`PortableGP.noise` to obtain the variance of a new measurement.  The MPC's
position-variance propagation (eq. 21f) uses the latent variance; coverage and
NLPD of measured velocities use latent + noise.

For ``exact`` the quadratic form is evaluated through the Cholesky factor ``L``
of ``K + sigma^2 I`` (``A = (LL^T)^{-1}``) for accuracy; ``j`` is the jitter that
gpytorch adds to the SVGP predictive covariance (0 for the others).  Where many
states are predicted at once at small cost (the Monte-Carlo plant) see
:mod:`pipeline.gp.grid`.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import solve_triangular


@dataclass
class PortableGP:
    """Closed-form GP prediction (see module doc).

    Attributes
    ----------
    variant : str
    Z : ndarray, shape (m, d)
        Support points.
    w : ndarray, shape (m,)
        Mean weights.
    mean_constant, outputscale, noise, jitter : float
    lengthscale : ndarray, shape (d,)
        Isotropic kernels store the same value ``d`` times.
    L : ndarray, shape (m, m), optional
        Lower Cholesky factor of ``K(Z, Z) + noise I`` (``exact``).
    A : ndarray, shape (m, m), optional
        Variance matrix (``sparse``, ``svgp``).
    """

    variant: str
    Z: np.ndarray
    w: np.ndarray
    mean_constant: float
    outputscale: float
    lengthscale: np.ndarray
    noise: float
    jitter: float = 0.0
    L: np.ndarray = None
    A: np.ndarray = None

    def __post_init__(self):
        self._Zs = np.ascontiguousarray((np.asarray(self.Z, dtype=float) / self.lengthscale).T)  # (d, m)

    def cross_kernel(self, a):
        """``k(a, Z)``, shape (n, m)."""
        a = np.atleast_2d(np.asarray(a, dtype=float)) / self.lengthscale
        sq = None
        for i, zi in enumerate(self._Zs):   # d is 2: one broadcast per input dimension, no temporaries of n x m x d
            t = (a[:, i:i + 1] - zi) ** 2
            sq = t if sq is None else sq + t
        return self.outputscale * np.exp(-0.5 * sq)

    def variance_from_kernel(self, k, rowwise=False):
        """Latent variance given ``k = k(a, Z)`` (see :meth:`predict`).

        ``rowwise``: evaluate each row as a batch of one.  BLAS does not promise that a row
        of a matrix-matrix product or solve (gemm / trsm) has the bits it has alone (gemv /
        trsv); on some processors they differ in the last place.  A lockstep batch of
        rollouts (:class:`pipeline.mpc.plant.Plant`) asks for it, so that a rollout's numbers
        do not depend on the other rollouts of its batch.
        """
        if rowwise and len(k) > 1:
            return np.concatenate([self.variance_from_kernel(k[b:b + 1]) for b in range(len(k))])
        if self.L is not None:
            v = solve_triangular(self.L, k.T, lower=True, check_finite=False)
            quad = np.sum(v**2, axis=0)
        else:
            quad = np.sum((k @ self.A) * k, axis=1)
        return np.maximum(self.outputscale + self.jitter - quad, 0.0)

    def predict(self, a, include_noise=False, rowwise=False):
        """Mean and variance at inputs ``a``.

        Parameters
        ----------
        a : array_like, shape (n, d) or (d,)
            Discrepancy states ``(v_H(k-1), v_leader(k-1))``.
        include_noise : bool
            Add the observation noise to the variance (default: latent only).
        rowwise : bool
            Each row's variance as if it were alone (see :meth:`variance_from_kernel`).

        Returns
        -------
        mean, var : ndarray, shape (n,)

        Examples
        --------
        >>> gp = PortableGP("exact", Z=np.zeros((1, 2)), w=np.array([1.0]), mean_constant=0.0,
        ...                 outputscale=1.0, lengthscale=np.ones(2), noise=1.0, L=np.array([[np.sqrt(2.0)]]))
        >>> m, v = gp.predict([0.0, 0.0])
        >>> float(m[0]), float(v[0])
        (1.0, 0.5)
        """
        k = self.cross_kernel(a)
        mean = self.mean_constant + (k * self.w).sum(axis=1)
        var = self.variance_from_kernel(k, rowwise)
        if include_noise:
            var = var + self.noise
        return mean, var

    def mean(self, a):
        """Mean only (cheaper: no quadratic form)."""
        return self.mean_constant + (self.cross_kernel(a) * self.w).sum(axis=1)

    # -- persistence --------------------------------------------------------
    def save(self, directory):
        """Write ``portable.npz`` (arrays) and ``portable.json`` (scalars) into ``directory``."""
        directory = Path(directory)
        self.save_to(directory / "portable.npz", directory / "portable.json")

    def save_to(self, npz_path, json_path):
        """Write the arrays and the scalars to the given paths."""
        arrays = {"Z": self.Z, "w": self.w, "lengthscale": self.lengthscale}
        if self.L is not None:
            arrays["L"] = self.L
        if self.A is not None:
            arrays["A"] = self.A
        with open(npz_path, "wb") as f:
            np.savez(f, **arrays)
        meta = {"variant": self.variant, "mean_constant": self.mean_constant, "outputscale": self.outputscale,
                "noise": self.noise, "jitter": self.jitter, "n_support": int(len(self.Z)),
                "variance": "latent (add noise for a new measurement)",
                "form": "mean = c + k(a,Z) w; var = outputscale + jitter - k(a,Z) A k(Z,a), A = inv(L L^T) when L is stored"}
        Path(json_path).write_text(json.dumps(meta, indent=2) + "\n")

    @classmethod
    def load(cls, directory):
        directory = Path(directory)
        meta = json.loads((directory / "portable.json").read_text())
        with np.load(directory / "portable.npz") as z:
            arrays = {k: z[k] for k in z.files}
        return cls(variant=meta["variant"], Z=arrays["Z"], w=arrays["w"], lengthscale=arrays["lengthscale"],
                   mean_constant=meta["mean_constant"], outputscale=meta["outputscale"], noise=meta["noise"],
                   jitter=meta["jitter"], L=arrays.get("L"), A=arrays.get("A"))
