"""The exact GP's marginal likelihood and the SGPR bound, with their closed-form gradients, against gpytorch's
automatic differentiation of the same models."""

import gpytorch
import numpy as np
import pytest
import torch
import yaml
from conftest import REPO

from pipeline.gp.marginal import DenseExactMarginalLogLikelihood, gaussian_log_density
from pipeline.gp.models import build, kernel_of
from pipeline.gp.sgpr import SparseMarginalLogLikelihood, root_gram
from pipeline.gp.train import fit, hyperparameters, linear_algebra, objective

PARAMS = yaml.safe_load((REPO / "params.yaml").read_text())


def problem(n=300, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 2)) * 3.0
    return X, np.sin(X[:, 0]) + 0.1 * X[:, 1] + 0.3 * rng.normal(size=n)


def away_from_the_start(model, likelihood, ard):
    """Every hyperparameter away from gpytorch's initial values, so that every gradient is non-trivial."""
    with torch.no_grad():
        kernel_of(model).outputscale = 1.7
        kernel_of(model).base_kernel.lengthscale = torch.tensor([[0.8, 2.5]] if ard else [[1.3]])
        likelihood.noise = 0.2
        model.mean_module.constant.fill_(0.4)
    model.train()
    likelihood.train()


def loss_and_grads(mll, model, x, y):
    for p in model.parameters():
        p.grad = None
    loss = -mll(model(x), y)
    loss.backward()
    return float(loss.detach()), [p.grad.clone() for p in model.parameters()]


@pytest.mark.parametrize("ard", [False, True])
def test_value_and_gradient_equal_gpytorchs(ard):
    X, y = problem()
    x_t, y_t = torch.tensor(X), torch.tensor(y)
    model, likelihood = build("exact", x_t, y_t, ard=ard)
    away_from_the_start(model, likelihood, ard)
    with gpytorch.settings.max_cholesky_size(6000):
        ref = loss_and_grads(gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model), model, x_t, y_t)
        new = loss_and_grads(DenseExactMarginalLogLikelihood(likelihood, model), model, x_t, y_t)
    assert new[0] == pytest.approx(ref[0], rel=1e-12)
    for g_new, g_ref in zip(new[1], ref[1]):
        assert torch.allclose(g_new, g_ref, rtol=1e-9, atol=1e-12)
        assert g_ref.abs().max() > 1e-4


def test_log_density_against_a_closed_form():
    """One dimension: log N(r; 0, k) = -r^2 / 2k - log(2 pi k) / 2, its derivatives r^2/2k^2 - 1/2k and -r/k."""
    k = torch.tensor([[2.5]], dtype=torch.float64, requires_grad=True)
    r = torch.tensor([1.5], dtype=torch.float64, requires_grad=True)
    value = gaussian_log_density(k, r)
    value.backward()
    assert float(value.detach()) == pytest.approx(-1.5**2 / 5.0 - 0.5 * np.log(2 * np.pi * 2.5), rel=1e-14)
    assert float(k.grad) == pytest.approx(1.5**2 / (2 * 2.5**2) - 1 / 5.0, rel=1e-12)
    assert float(r.grad) == pytest.approx(-1.5 / 2.5, rel=1e-12)


def test_the_cg_path_above_max_cholesky_size_is_gpytorchs():
    X, y = problem(n=120)
    x_t, y_t = torch.tensor(X), torch.tensor(y)
    model, likelihood = build("exact", x_t, y_t)
    model.train()
    likelihood.train()
    p = dict(PARAMS["gp"]["exact"], max_cholesky_size=50)
    with linear_algebra(p):
        ref = loss_and_grads(gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model), model, x_t, y_t)
        new = loss_and_grads(objective("exact", model, likelihood, len(y)), model, x_t, y_t)
    assert new[0] == ref[0]
    for g_new, g_ref in zip(new[1], ref[1]):
        assert torch.equal(g_new, g_ref)


def test_training_reaches_gpytorchs_optimum(monkeypatch):
    """L-BFGS on the closed-form gradient ends where it ends on gpytorch's (same data, start and seed)."""
    X, y = problem()
    p = PARAMS["gp"]["exact"]
    new = hyperparameters(*_model(fit("exact", X, y, p, seed=0)))
    monkeypatch.setattr("pipeline.gp.train.DenseExactMarginalLogLikelihood", gpytorch.mlls.ExactMarginalLogLikelihood)
    ref = hyperparameters(*_model(fit("exact", X, y, p, seed=0)))
    for key in ("outputscale", "noise", "mean_constant"):
        assert new[key] == pytest.approx(ref[key], rel=1e-5)
    assert new["lengthscale"] == pytest.approx(ref["lengthscale"], rel=1e-5)


def _model(res):
    return res.model, res.likelihood


def sparse_model(ard, n=400, m=25, seed=1):
    X, y = problem(n=n, seed=seed)
    x_t, y_t = torch.tensor(X), torch.tensor(y)
    model, likelihood = build("sparse", x_t, y_t, ard=ard, inducing=x_t[:m].clone() + 0.1)
    away_from_the_start(model, likelihood, ard)
    return model, likelihood, x_t, y_t


@pytest.mark.parametrize("ard", [False, True])
def test_sgpr_bound_and_its_gradient_equal_gpytorchs(ard):
    # gpytorch's InducingPointKernel objective (the low-rank marginal likelihood plus its trace term) against the
    # two-products form; the inducing points' gradient included
    model, likelihood, x_t, y_t = sparse_model(ard)
    ref = loss_and_grads(gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model), model, x_t, y_t)
    new = loss_and_grads(SparseMarginalLogLikelihood(likelihood, model), model, x_t, y_t)
    assert new[0] == pytest.approx(ref[0], rel=1e-12)
    for g_new, g_ref in zip(new[1], ref[1]):   # to rounding of the largest entry: gpytorch's squared distance is
        scale = g_ref.abs().max()              # |x|^2 + |z|^2 - 2 x.z, which cancels near the inducing points
        assert scale > 1e-4
        assert torch.allclose(g_new, g_ref, rtol=1e-9, atol=1e-9 * float(scale))


def test_root_gram_gradient_against_finite_differences():
    # a second, independent check of the hand-written backward: central differences of a scalar of (R'R, R'r)
    f64 = dict(dtype=torch.float64)
    rng = np.random.default_rng(3)
    X = torch.tensor(rng.normal(size=(40, 2)), **f64)
    Z = torch.tensor(rng.normal(size=(6, 2)), **f64, requires_grad=True)
    ls = torch.tensor([0.7, 1.9], **f64, requires_grad=True)
    s = torch.tensor(1.3, **f64, requires_grad=True)
    r = torch.tensor(rng.normal(size=40), **f64, requires_grad=True)
    V = torch.tensor(rng.normal(size=(6, 6)), **f64, requires_grad=True)
    weights = torch.tensor(rng.normal(size=(6, 6)), **f64)

    def scalar(Z, ls, s, r, V):
        W, c = root_gram(X, Z, ls, s, r, V)
        return (weights * W).sum() + (c ** 3).sum()

    assert torch.autograd.gradcheck(scalar, (Z, ls, s, r, V), eps=1e-6, atol=1e-6, rtol=1e-5)


def test_sparse_training_follows_gpytorchs():
    """Adam on the two-products bound ends where it ends on gpytorch's own (same data, start, seed and steps; their
    roundoff differences grow over the steps to about 1e-8)."""
    X, y = problem(n=600)
    p = dict(PARAMS["gp"]["sparse"], iterations=40, num_inducing=20)
    new = hyperparameters(*_model(fit("sparse", X, y, p, seed=0)))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("pipeline.gp.train.SparseMarginalLogLikelihood", gpytorch.mlls.ExactMarginalLogLikelihood)
        ref = hyperparameters(*_model(fit("sparse", X, y, p, seed=0)))
    for key in ("outputscale", "noise", "mean_constant"):
        assert new[key] == pytest.approx(ref[key], rel=1e-6)
    assert new["lengthscale"] == pytest.approx(ref["lengthscale"], rel=1e-6)
