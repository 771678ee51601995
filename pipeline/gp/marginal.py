"""The exact GP's log marginal likelihood on the dense Cholesky path, with its gradient in closed form.

For ``y ~ N(m, K)`` (``K`` the kernel matrix plus the noise),

    log p(y) = -1/2 r' K^-1 r - 1/2 log|K| - n/2 log 2 pi,      r = y - m,

    d log p / dK = 1/2 (alpha alpha' - K^-1),    d log p / dr = -alpha,    alpha = K^-1 r.

gpytorch's :class:`~gpytorch.mlls.ExactMarginalLogLikelihood` gets the same gradient by automatic
differentiation through the Cholesky factor and its triangular solves: about six ``n^3`` operations per
evaluation against one factorisation and one ``cholesky_inverse`` here (on one thread at 1,080 rows, a
per-driver plant GP of the 100-driver set: 127 ms per evaluation against gpytorch's 324 ms).  The factor
is gpytorch's own (:func:`linear_operator.utils.cholesky.psd_safe_cholesky`: the same jitter when ``K``
is numerically singular), so the value is gpytorch's to rounding; the test compares value and gradient
with gpytorch's on the same model.
"""

import math

import gpytorch
import torch
from linear_operator.utils.cholesky import psd_safe_cholesky


class _GaussianLogDensity(torch.autograd.Function):
    """``log N(r; 0, K)`` of a dense ``K`` (n, n) and residual ``r`` (n,), differentiable in both."""

    @staticmethod
    def forward(ctx, K, r):
        L = psd_safe_cholesky(K)
        alpha = torch.cholesky_solve(r.unsqueeze(-1), L).squeeze(-1)
        ctx.save_for_backward(L, alpha)
        logdet = 2.0 * torch.log(torch.diagonal(L)).sum()
        return -0.5 * (torch.dot(r, alpha) + logdet + r.numel() * math.log(2.0 * math.pi))

    @staticmethod
    def backward(ctx, grad):
        L, alpha = ctx.saved_tensors
        dK = None
        if ctx.needs_input_grad[0]:
            dK = (0.5 * grad) * (torch.outer(alpha, alpha) - torch.cholesky_inverse(L))
        dr = -grad * alpha if ctx.needs_input_grad[1] else None
        return dK, dr


def gaussian_log_density(K, r):
    """``log N(r; 0, K)`` for a dense covariance ``K`` (n, n) and a residual ``r`` (n,).

    Parameters
    ----------
    K : Tensor (n, n)
        Symmetric positive definite (jitter added as gpytorch does when its Cholesky fails).
    r : Tensor (n,)

    Returns
    -------
    Tensor
        The scalar log density, with the closed-form gradient of the module doc.

    Examples
    --------
    >>> import torch
    >>> K = torch.tensor([[2.0, 0.5], [0.5, 1.0]], dtype=torch.float64)
    >>> r = torch.tensor([1.0, -1.0], dtype=torch.float64)
    >>> ref = torch.distributions.MultivariateNormal(torch.zeros(2, dtype=torch.float64), K).log_prob(r)
    >>> bool(torch.isclose(gaussian_log_density(K, r), ref))
    True
    """
    return _GaussianLogDensity.apply(K, r)


class DenseExactMarginalLogLikelihood(gpytorch.mlls.ExactMarginalLogLikelihood):
    """:class:`gpytorch.mlls.ExactMarginalLogLikelihood` (per data point) with the dense Cholesky path of the
    module doc, for a non-batched exact GP with a Gaussian likelihood.

    Above ``gpytorch.settings.max_cholesky_size`` rows (the exact variant's CG path) it is gpytorch's own.
    """

    def forward(self, function_dist, target, *params, **kwargs):
        n = function_dist.event_shape.numel()
        if n > gpytorch.settings.max_cholesky_size.value() or target.dim() != 1:
            return super().forward(function_dist, target, *params, **kwargs)
        output = self.likelihood(function_dist, *params, **kwargs)
        K = output.lazy_covariance_matrix.to_dense()
        res = gaussian_log_density(K, target - output.mean)
        res = self._add_other_terms(res, params)
        return res.div_(n)
