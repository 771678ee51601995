"""Reduce a trained gpytorch model to a :class:`~pipeline.gp.portable.PortableGP`.

The weights and variance factors are taken from gpytorch's own prediction
caches (or recomputed with the same formulas and jitter), so that the numpy
predictor reproduces ``likelihood(model(a))`` / ``model(a)`` to rounding error.
"""

import gpytorch
import numpy as np
import torch

from pipeline.gp.models import kernel_of
from pipeline.gp.portable import PortableGP
from pipeline.gp.optimise import CHOLESKY_LIMIT


def _common(model, likelihood, d):
    kern = kernel_of(model)
    ls = kern.base_kernel.lengthscale.detach().numpy().ravel()
    if ls.size == 1:
        ls = np.repeat(ls, d)
    return dict(mean_constant=float(model.mean_module.constant.detach()), outputscale=float(kern.outputscale.detach()),
                lengthscale=ls.astype(float), noise=float(likelihood.noise.detach()))


def to_portable(variant, model, likelihood, train_x):
    """Export a trained model (in eval mode) to the closed form of :mod:`pipeline.gp.portable`.

    Parameters
    ----------
    variant : {"exact", "sparse", "svgp"}
    model, likelihood
        As returned by :func:`pipeline.gp.train.fit`.
    train_x : ndarray, shape (n, d)
        The training inputs (the support points of ``exact``).
    """
    model.eval()
    likelihood.eval()
    X = torch.tensor(train_x, dtype=torch.float64)
    d = X.shape[-1]
    common = _common(model, likelihood, d)
    with torch.no_grad(), gpytorch.settings.max_cholesky_size(CHOLESKY_LIMIT):
        if variant == "exact":
            model(X[:1])  # populate the prediction strategy
            w = model.prediction_strategy.mean_cache.numpy()
            K = model.covar_module(X).to_dense() + likelihood.noise * torch.eye(len(X), dtype=X.dtype)
            L = torch.linalg.cholesky(K).numpy()
            return PortableGP("exact", Z=train_x.astype(float).copy(), w=w.astype(float), L=L, **common)
        if variant == "sparse":
            model(X[:1])
            ipk = model.covar_module
            Z = ipk.inducing_points.detach()
            inv_root = ipk._inducing_inv_root                    # K_ZZ^{-1/2} (upper-inverse)
            K_ZX = ipk.base_kernel(Z, X).to_dense()
            w = inv_root @ (inv_root.mT @ (K_ZX @ model.prediction_strategy.mean_cache))
            A = inv_root @ model.prediction_strategy.covar_cache @ inv_root.mT
            return PortableGP("sparse", Z=Z.numpy().copy(), w=w.numpy(), A=A.numpy(), **common)
        if variant == "svgp":
            strat = model.variational_strategy
            Z = strat.inducing_points.detach()
            jitter = strat.jitter_val
            Kzz = model.covar_module(Z).to_dense() + jitter * torch.eye(len(Z), dtype=Z.dtype)
            Lz = torch.linalg.cholesky(Kzz)
            m = strat._variational_distribution.variational_mean.detach()
            S_root = strat._variational_distribution.chol_variational_covar.detach().tril()
            S = S_root @ S_root.mT
            Linv = torch.linalg.solve_triangular(Lz, torch.eye(len(Z), dtype=Z.dtype), upper=False)
            w = Linv.mT @ m
            A = Linv.mT @ (torch.eye(len(Z), dtype=Z.dtype) - S) @ Linv
            return PortableGP("svgp", Z=Z.numpy().copy(), w=w.numpy(), A=A.numpy(), jitter=float(jitter), **common)
    raise ValueError(f"unknown GP variant {variant!r}")


def torch_predict(model, likelihood, a):
    """Reference prediction through gpytorch: latent mean and variance at ``a``."""
    with torch.no_grad(), gpytorch.settings.max_cholesky_size(CHOLESKY_LIMIT):
        f = model(torch.as_tensor(np.atleast_2d(a), dtype=torch.float64))
        return f.mean.numpy(), f.variance.numpy()


def load_gpytorch(directory):
    """Rebuild a trained ``(model, likelihood)`` from ``models/gp/<variant>/`` (eval mode)."""
    import json
    from pathlib import Path

    from pipeline.gp.models import build

    directory = Path(directory)
    meta = json.loads((directory / "model.json").read_text())
    with np.load(directory / "rebuild.npz") as z:
        x = torch.as_tensor(z["train_x"], dtype=torch.float64)
        y = torch.as_tensor(z["train_y"], dtype=torch.float64)
        inducing = torch.as_tensor(z["inducing"], dtype=torch.float64) if z["inducing"].size else None
    model, likelihood = build(meta["variant"], x, y, ard=meta["params"].get("ard", False), inducing=inducing)
    model.load_state_dict(torch.load(directory / "state_dict.pt", weights_only=True))
    likelihood.load_state_dict(torch.load(directory / "likelihood_state_dict.pt", weights_only=True))
    model.eval()
    likelihood.eval()
    return model, likelihood
