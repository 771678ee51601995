"""The exact GP's marginal likelihood and the SGPR bound, with their closed-form gradients, against gpytorch's
automatic differentiation of the same models."""

import gpytorch
import numpy as np
import pytest
import torch
import yaml
from helpers import REPO

from pipeline.gp.marginal import DenseExactMarginalLogLikelihood, ExactObjective
from pipeline.gp.models import build, kernel_of
from pipeline.gp.sgpr import SparseMarginalLogLikelihood, root_gram
from pipeline.gp.settings import GPVariant
from pipeline.gp.optimise import linear_algebra, objective
from pipeline.gp.train import fit, hyperparameters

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


def test_one_point_against_a_closed_form():
    """One point: log N(y; m, k) = -(y - m)^2 / 2k - log(2 pi k) / 2 with k = s2 + sigma^2, whose derivatives in s2
    and sigma^2 are (y - m)^2 / 2k^2 - 1/2k, in m (y - m)/k, and in the lengthscale 0 (no pair of points)."""
    s2, noise, m, y = 1.7, 0.8, 0.3, 1.8
    value, g = ExactObjective(np.array([[0.4, -1.0]]), np.array([y])).value_and_gradient(s2, np.array([2.0]), noise, m)
    k = s2 + noise
    assert value == pytest.approx(-(y - m) ** 2 / (2 * k) - 0.5 * np.log(2 * np.pi * k), rel=1e-14)
    assert g["outputscale"] == pytest.approx((y - m) ** 2 / (2 * k ** 2) - 1 / (2 * k), rel=1e-12)
    assert g["noise"] == pytest.approx((y - m) ** 2 / (2 * k ** 2) - 1 / (2 * k), rel=1e-12)
    assert g["mean"] == pytest.approx((y - m) / k, rel=1e-12)
    assert g["lengthscale"][0] == 0.0


@pytest.mark.parametrize("ard", [False, True])
def test_gradient_against_finite_differences(ard):
    X, y = problem(n=60, seed=4)
    obj = ExactObjective(X, y, ard=ard)
    at = {"outputscale": 1.3, "lengthscale": np.array([0.9, 2.1]) if ard else np.array([1.4]), "noise": 0.15,
          "mean": -0.2}
    _, g = obj.value_and_gradient(**at)
    for key in at:
        for j in range(np.size(at[key])):
            h = 1e-6 * max(1.0, abs(np.ravel(at[key])[j]))

            def moved(step):
                v = {k: (np.array(x, dtype=float) if k == key else x) for k, x in at.items()}
                if np.ndim(v[key]):
                    v[key][j] += step
                else:
                    v[key] = float(v[key]) + step
                return obj.value_and_gradient(**v)[0]
            fd = (moved(h) - moved(-h)) / (2 * h)
            assert np.ravel(g[key])[j] == pytest.approx(fd, rel=1e-6, abs=1e-7)


def test_singular_kernel_takes_gpytorchs_jitter():
    """Two equal inputs without noise: K is singular, the first factorisation fails and 1e-8 is added."""
    X = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    obj = ExactObjective(X, np.array([0.1, 0.1, -0.5]))
    value, _ = obj.value_and_gradient(1.0, np.array([1.0]), 0.0, 0.0)
    assert obj.jitter > 0 and np.isfinite(value)


def test_a_far_line_search_point_gives_a_nan_gradient_without_a_warning():
    """Outputscale and lengthscale underflowed to 0 (L-BFGS's line search far out): the kernel is the noise alone,
    the value is the closed form of N(y; m, sigma^2 I), the lengthscale's gradient NaN, and nothing is printed."""
    import warnings

    X, y = np.random.default_rng(0).normal(size=(20, 2)), np.random.default_rng(1).normal(size=20)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        value, grads = ExactObjective(X, y).value_and_gradient(0.0, np.array([1e-110]), 0.5, 0.0)
    assert value == pytest.approx(-0.5 * (y @ y / 0.5 + 20 * np.log(0.5) + 20 * np.log(2 * np.pi)), rel=1e-12)
    assert np.isnan(grads["lengthscale"]).all() and np.isfinite(grads["noise"])


def test_the_cg_path_above_max_cholesky_size_is_gpytorchs():
    X, y = problem(n=120)
    x_t, y_t = torch.tensor(X), torch.tensor(y)
    model, likelihood = build("exact", x_t, y_t)
    model.train()
    likelihood.train()
    p = GPVariant.of("exact", dict(PARAMS["gp"]["exact"], max_cholesky_size=50))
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
    new = hyperparameters(*_model(fit(GPVariant.of("exact", p), X, y, seed=0)))
    monkeypatch.setattr("pipeline.gp.optimise.DenseExactMarginalLogLikelihood", gpytorch.mlls.ExactMarginalLogLikelihood)
    ref = hyperparameters(*_model(fit(GPVariant.of("exact", p), X, y, seed=0)))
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
    new = hyperparameters(*_model(fit(GPVariant.of("sparse", p), X, y, seed=0)))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("pipeline.gp.optimise.SparseMarginalLogLikelihood", gpytorch.mlls.ExactMarginalLogLikelihood)
        ref = hyperparameters(*_model(fit(GPVariant.of("sparse", p), X, y, seed=0)))
    for key in ("outputscale", "noise", "mean_constant"):
        assert new[key] == pytest.approx(ref[key], rel=1e-6)
    assert new["lengthscale"] == pytest.approx(ref["lengthscale"], rel=1e-6)


def test_root_gram_in_blocks_equals_it_in_one(monkeypatch):
    # the products summed over blocks of rows (the 100-driver set's fits) against one block (the default study's):
    # the same values and gradients to rounding
    from pipeline.gp import sgpr

    f64 = dict(dtype=torch.float64)
    rng = np.random.default_rng(5)
    X = torch.tensor(rng.normal(size=(50, 2)), **f64)
    results = []
    for rows in (10**6, 7):
        monkeypatch.setattr(sgpr, "BLOCK_ROWS", rows)
        Z = torch.tensor(rng.normal(size=(6, 2)), **f64) if not results else results[0][0].detach().clone()
        Z.requires_grad_(True)
        ls = torch.tensor([0.7, 1.9], **f64, requires_grad=True)
        s = torch.tensor(1.3, **f64, requires_grad=True)
        r = torch.tensor(np.linspace(-1.0, 1.0, 50), **f64, requires_grad=True)
        V = torch.tensor(np.triu(np.ones((6, 6))) + np.eye(6), **f64, requires_grad=True)
        W, c = root_gram(X, Z, ls, s, r, V)
        ((W * torch.arange(36, **f64).reshape(6, 6)).sum() + (c ** 2).sum()).backward()
        results.append((Z, [W.detach(), c.detach(), Z.grad, ls.grad, s.grad, r.grad, V.grad]))
    for a, b in zip(results[0][1], results[1][1]):
        assert torch.allclose(a, b, rtol=1e-12, atol=1e-12 * float(a.abs().max()))
