"""The exact GP's log marginal likelihood on LAPACK, with its gradient in closed form.

For ``y ~ N(m 1, K)``, ``K = s2 k(X, X) + sigma^2 I`` with the SE kernel of eq. (5)
(``k = exp(-1/2 sum_j (x_j - x'_j)^2 / l_j^2)``, one lengthscale or one per input) and
``r = y - m 1`` (Rasmussen and Williams 2006, eq. 2.30 and 5.9),

    log p(y) = -1/2 r' K^-1 r - 1/2 log|K| - n/2 log 2 pi,

    d log p / d theta = 1/2 tr(G dK/dtheta),    G = alpha alpha' - K^-1,    alpha = K^-1 r,

    dK/ds2 = k,    dK/dl_j = s2 k * D_j / l_j^3,    dK/dsigma^2 = I,    d log p / dm = sum(alpha),

with ``D_j`` the squared differences of input ``j``.  One evaluation is one Cholesky factorisation
(``dpotrf``), one inverse from it (``dpotri``) and a fixed number of elementwise passes over ``n x n``
arrays (the kernel, its exponential, ``G`` and the traces of ``G dK``): the LAPACK floor plus ``O(n^2)``.
The traces use only the lower triangle that ``dpotri`` fills (off-diagonal terms counted twice).  The
squared differences and the triangle's weights are computed once per training set, and the ``n x n``
buffers are reused from one evaluation to the next.

When the factorisation fails (``K`` numerically singular), jitter is added to the diagonal as gpytorch's
:func:`linear_operator.utils.cholesky.psd_safe_cholesky` does (1e-8 for float64, ten times more on each
of three tries), so the value is gpytorch's :class:`~gpytorch.mlls.ExactMarginalLogLikelihood`'s to
rounding; ``tests/test_gp_marginal.py`` compares value and gradient with gpytorch's on the same model.

References
----------
C. E. Rasmussen and C. K. I. Williams, *Gaussian Processes for Machine Learning*, MIT Press, 2006,
sections 2.2 and 5.4.1.
"""

import math

import gpytorch
import numpy as np
import torch
from linear_operator.utils.errors import NanError, NotPSDError
from scipy.linalg import lapack

#: jitter of the retried factorisation (gpytorch's ``cholesky_jitter`` for float64) and how many tries
JITTER, JITTER_TRIES = 1e-8, 3


class ExactObjective:
    """``log p(y)`` of eq. (2.30) and its gradient for one training set ``(X, y)``, on LAPACK.

    Parameters
    ----------
    X : ndarray (n, d)
    y : ndarray (n,)
    ard : bool
        One lengthscale per input (else one for all).

    Examples
    --------
    >>> import numpy as np
    >>> X, y = np.array([[0.0, 0.0], [1.0, 0.5]]), np.array([1.0, -1.0])
    >>> K = 2.0 * np.exp(-0.5 * 1.25 / 1.5**2) * (1 - np.eye(2)) + (2.0 + 0.1) * np.eye(2)
    >>> ref = -0.5 * y @ np.linalg.solve(K, y) - 0.5 * np.linalg.slogdet(K)[1] - np.log(2 * np.pi)
    >>> value, _ = ExactObjective(X, y).value_and_gradient(2.0, np.array([1.5]), 0.1, 0.0)
    >>> bool(np.isclose(value, ref))
    True
    """

    def __init__(self, X, y, ard=False):
        X = np.asarray(X, dtype=float)
        self.y = np.asarray(y, dtype=float)
        n = len(self.y)
        cols = [X[:, [j]] for j in range(X.shape[1])] if ard else [X]
        # squared differences (one array per lengthscale), the lower triangle's weights (2 below the diagonal,
        # 1 on it) and the weighted differences: all Fortran-ordered, as LAPACK works on them in place
        self.D = [np.asfortranarray(((c[:, None, :] - c[None, :, :]) ** 2).sum(-1)) for c in cols]
        self.weights = np.asfortranarray(np.tril(np.full((n, n), 2.0), -1) + np.eye(n))
        self.weighted = [self.weights * d for d in self.D]
        self._k = np.empty((n, n), order="F")
        self._K = np.empty((n, n), order="F")
        self.jitter = 0.0

    @staticmethod
    def _dot(a, b):
        return float(np.dot(a.ravel(order="K"), b.ravel(order="K")))

    def value_and_gradient(self, outputscale, lengthscale, noise, mean):
        """``(log p(y), {"outputscale", "lengthscale" (array), "noise", "mean"})`` at these hyperparameters.

        Raises
        ------
        linear_operator.utils.errors.NotPSDError
            When ``K`` is not positive definite even with the jitter of the module doc.
        linear_operator.utils.errors.NanError
            When a hyperparameter is not finite (as gpytorch's factorisation of a NaN matrix).
        """
        ls = np.atleast_1d(np.asarray(lengthscale, dtype=float))
        if not (np.isfinite(ls).all() and math.isfinite(outputscale) and math.isfinite(noise) and math.isfinite(mean)):
            raise NanError("the exact GP's hyperparameters are not finite: the kernel matrix would be NaN")
        n = len(self.y)
        k, K = self._k, self._K
        np.multiply(self.D[0], -0.5 / ls[0] ** 2, out=k)
        for d, l in zip(self.D[1:], ls[1:]):
            k -= (0.5 / l ** 2) * d
        np.exp(k, out=k)
        diag = np.einsum("ii->i", K)   # a view of K's diagonal
        for tries in range(JITTER_TRIES + 1):
            jitter = 0.0 if tries == 0 else JITTER * 10.0 ** (tries - 1)
            np.multiply(k, outputscale, out=K)
            diag += noise + jitter
            L, info = lapack.dpotrf(K, lower=1, clean=0, overwrite_a=1)
            if info == 0:
                break
        else:
            raise NotPSDError(f"Matrix not positive definite after repeatedly adding jitter up to {jitter:.1e}")
        self.jitter = jitter
        r = self.y - mean
        alpha, _ = lapack.dpotrs(L, r, lower=1)
        logdet = 2.0 * np.log(np.einsum("ii->i", L)).sum()
        value = -0.5 * (float(r @ alpha) + logdet + n * math.log(2.0 * math.pi))
        G, info = lapack.dpotri(L, lower=1, overwrite_c=1)   # K^-1 in the lower triangle, in place
        if info != 0:
            raise NotPSDError(f"dpotri failed (info {info})")
        G *= -1.0
        G += np.outer(alpha, alpha)                        # G = alpha alpha' - K^-1 (lower triangle)
        trace_noise = float(np.einsum("ii->i", G).sum())
        G *= k                                             # G * k: the kernel terms of every trace
        # at a line-search point far out (an outputscale and a lengthscale that underflowed to 0) the lengthscale's
        # gradient is 0 / 0: NaN, without a warning (gpytorch's is NaN there too); the optimiser's next point is then
        # NaN, which training takes as a point it cannot evaluate (pipeline.gp.optimise.optimise_full)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            grads = {"outputscale": 0.5 * self._dot(self.weights, G),
                     "lengthscale": np.array([0.5 * outputscale / l ** 3 * self._dot(w, G)
                                              for w, l in zip(self.weighted, ls)]),
                     "noise": 0.5 * trace_noise, "mean": float(alpha.sum())}
        return value, grads


class _LogMarginal(torch.autograd.Function):
    """``log p(y)`` as a function of the hyperparameter tensors, its gradient from :class:`ExactObjective`."""

    @staticmethod
    def forward(ctx, outputscale, lengthscale, noise, mean, objective):
        value, g = objective.value_and_gradient(float(outputscale), lengthscale.detach().cpu().numpy().ravel(),
                                                float(noise.reshape(-1)[0]), float(mean.reshape(-1)[0]))
        like = dict(dtype=outputscale.dtype, device=outputscale.device)
        ctx.grads = (torch.tensor(g["outputscale"], **like).reshape(outputscale.shape),
                     torch.tensor(g["lengthscale"], **like).reshape(lengthscale.shape),
                     torch.tensor(g["noise"], **like).reshape(noise.shape),
                     torch.tensor(g["mean"], **like).reshape(mean.shape))
        return torch.tensor(value, **like)

    @staticmethod
    def backward(ctx, grad):
        return tuple(grad * g for g in ctx.grads) + (None,)


class DenseExactMarginalLogLikelihood(gpytorch.mlls.ExactMarginalLogLikelihood):
    """:class:`gpytorch.mlls.ExactMarginalLogLikelihood` (per data point) on LAPACK (:class:`ExactObjective`) for
    this toolkit's exact GP (constant mean, scaled SE kernel, Gaussian noise) on its training data.

    Above ``gpytorch.settings.max_cholesky_size`` rows (the exact variant's CG path), or for any other model or
    inputs, it is gpytorch's own.
    """

    def __init__(self, likelihood, model):
        super().__init__(likelihood, model)
        self._objective = None

    def objective(self):
        """The :class:`ExactObjective` of the model's training data, built on first use."""
        if self._objective is None:
            x, = self.model.train_inputs
            kern = self.model.covar_module.base_kernel
            self._objective = ExactObjective(x.detach().cpu().numpy(), self.model.train_targets.detach().cpu().numpy(),
                                             ard=kern.ard_num_dims is not None and kern.ard_num_dims > 1)
        return self._objective

    def _direct(self, function_dist, target):
        model = self.model
        n = function_dist.event_shape.numel()
        return (n <= gpytorch.settings.max_cholesky_size.value() and target.dim() == 1
                and isinstance(self.likelihood, gpytorch.likelihoods.GaussianLikelihood)
                and isinstance(getattr(model, "mean_module", None), gpytorch.means.ConstantMean)
                and isinstance(getattr(model, "covar_module", None), gpytorch.kernels.ScaleKernel)
                and isinstance(model.covar_module.base_kernel, gpytorch.kernels.RBFKernel)
                and n == len(model.train_targets) and torch.equal(target, model.train_targets))

    def forward(self, function_dist, target, *params, **kwargs):
        if params or kwargs or not self._direct(function_dist, target):
            return super().forward(function_dist, target, *params, **kwargs)
        kern = self.model.covar_module
        res = _LogMarginal.apply(kern.outputscale, kern.base_kernel.lengthscale, self.likelihood.noise,
                                 self.model.mean_module.constant, self.objective())
        res = self._add_other_terms(res, params)
        return res.div(function_dist.event_shape.numel())
