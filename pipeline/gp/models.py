"""gpytorch models of the discrepancy g(a) of eq. (9b), with the SE kernel of eq. (5).

Each model takes ``ard`` (one lengthscale per input instead of the paper's
isotropic one) and is rebuilt from :func:`build` plus its ``state_dict``.
"""

import gpytorch

from pipeline.gp.variants import VARIANTS


def se_kernel(ard, n_inputs=2):
    """Scaled squared-exponential kernel, eq. (5)."""
    base = gpytorch.kernels.RBFKernel(ard_num_dims=n_inputs if ard else None)
    return gpytorch.kernels.ScaleKernel(base)


class ExactGP(gpytorch.models.ExactGP):
    """Exact GP regression, eq. (6)-(7): constant mean, SE kernel, Gaussian noise."""

    def __init__(self, train_x, train_y, likelihood, ard=False):
        super().__init__(train_x, train_y, likelihood)
        self.mean_module = gpytorch.means.ConstantMean()
        self.covar_module = se_kernel(ard, train_x.shape[-1])

    def forward(self, x):
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


class SparseGP(gpytorch.models.ExactGP):
    """SGPR (Titsias 2009) through :class:`gpytorch.kernels.InducingPointKernel`."""

    def __init__(self, train_x, train_y, likelihood, inducing, ard=False):
        super().__init__(train_x, train_y, likelihood)
        self.mean_module = gpytorch.means.ConstantMean()
        self.base_covar_module = se_kernel(ard, train_x.shape[-1])
        self.covar_module = gpytorch.kernels.InducingPointKernel(
            self.base_covar_module, inducing_points=inducing.clone(), likelihood=likelihood)

    def forward(self, x):
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


class VariationalGP(gpytorch.models.ApproximateGP):
    """SVGP (Hensman et al. 2013): whitened variational strategy, learned inducing points."""

    def __init__(self, inducing, ard=False):
        dist = gpytorch.variational.CholeskyVariationalDistribution(inducing.shape[0])
        strategy = gpytorch.variational.VariationalStrategy(self, inducing.clone(), dist, learn_inducing_locations=True)
        super().__init__(strategy)
        self.mean_module = gpytorch.means.ConstantMean()
        self.covar_module = se_kernel(ard, inducing.shape[-1])

    def forward(self, x):
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def build(variant, train_x, train_y, ard=False, inducing=None):
    """A fresh ``(model, likelihood)`` pair, float64, for one variant.

    Parameters
    ----------
    variant : {"exact", "sparse", "svgp"}
    train_x, train_y : torch.Tensor
    ard : bool
    inducing : torch.Tensor, optional
        Initial inducing locations (``sparse`` and ``svgp``).
    """
    likelihood = gpytorch.likelihoods.GaussianLikelihood().double()
    if variant == "exact":
        model = ExactGP(train_x, train_y, likelihood, ard)
    elif variant == "sparse":
        model = SparseGP(train_x, train_y, likelihood, inducing, ard)
    elif variant == "svgp":
        model = VariationalGP(inducing, ard)
    else:
        raise ValueError(f"unknown GP variant {variant!r}; use one of {', '.join(VARIANTS)}")
    return model.double(), likelihood


def kernel_of(model):
    """The :class:`ScaleKernel` holding outputscale and lengthscale(s)."""
    return model.base_covar_module if isinstance(model, SparseGP) else model.covar_module
