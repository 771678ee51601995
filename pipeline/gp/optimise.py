"""The optimiser's side of fitting a GP: the objective each variant maximises, the torch optimiser, one step.

:func:`objective` is the exact marginal likelihood in closed form (:mod:`pipeline.gp.marginal`), the SGPR bound
(:mod:`pipeline.gp.sgpr`) or the ELBO (svgp); :func:`optimiser` Adam or L-BFGS with a strong Wolfe line search;
:func:`optimise_full` and :func:`optimise_svgp` the loops :func:`pipeline.gp.train.fit` runs, full batch to a
tolerance or mini-batch epochs.  :func:`step` is shared with the size probe (:mod:`pipeline.gp.sizing`).
"""

import math

import gpytorch
import torch
from linear_operator.utils.errors import NanError, NotPSDError

from pipeline.gp.marginal import DenseExactMarginalLogLikelihood
from pipeline.gp.sgpr import SparseMarginalLogLikelihood
from pipeline.gp.variants import svgp_epochs

#: gpytorch switches to iterative (CG/Lanczos) solves above 800 points by
#: default; sparse, svgp and every export use dense Cholesky up to this size, which
#: keeps prediction exact and reproducible.  The exact variant's training switches at
#: its own ``max_cholesky_size`` (params), above which it runs gpytorch's conjugate
#: gradients and stochastic Lanczos quadrature (:func:`linear_algebra`).
CHOLESKY_LIMIT = 100_000


def linear_algebra(v):
    """gpytorch settings of an exact GP's training: dense Cholesky up to ``max_cholesky_size`` points, CG above.

    Above it the solves are conjugate gradients (``cg_tolerance``) and the log
    determinant is stochastic Lanczos quadrature (``lanczos_iterations`` steps) with
    ``num_trace_samples`` probe vectors, fixed for the whole run (``deterministic_probes``) so that the loss is a
    deterministic function of the hyperparameters (L-BFGS's line search needs that)
    and the same seed gives the same model.  ``max_preconditioner_size`` (rank of a
    pivoted-Cholesky preconditioner) defaults to 0: combined with fixed probes, the
    installed gpytorch's preconditioned log determinant is far off (-657 against an
    exact -4.5 on the default data's discrepancies; random probes scatter around the
    exact value), which drove L-BFGS to a zero lengthscale.  (linear_operator marks
    fixed probes as deprecated; without a preconditioner they are what makes the
    objective deterministic, so the deprecation warning is silenced here.)
    """
    import contextlib
    import warnings

    stack = contextlib.ExitStack()
    stack.enter_context(warnings.catch_warnings())
    warnings.filterwarnings("ignore", message="The deterministic probes feature is now deprecated")
    stack.enter_context(gpytorch.settings.max_cholesky_size(int(v.max_cholesky_size)))
    stack.enter_context(gpytorch.settings.cg_tolerance(float(v.cg_tolerance)))
    stack.enter_context(gpytorch.settings.max_preconditioner_size(int(v.max_preconditioner_size)))
    stack.enter_context(gpytorch.settings.num_trace_samples(int(v.num_trace_samples)))
    stack.enter_context(gpytorch.settings.max_lanczos_quadrature_iterations(int(v.lanczos_iterations)))
    stack.enter_context(gpytorch.settings.deterministic_probes(True))
    return stack


def objective(variant, model, likelihood, n_data):
    """What training maximises: the exact marginal likelihood (exact, sparse) or the ELBO of eq. (svgp)."""
    if variant == "svgp":
        return gpytorch.mlls.VariationalELBO(likelihood, model, num_data=n_data)
    if variant == "exact":   # gpytorch's, its gradient in closed form on the dense Cholesky path
        return DenseExactMarginalLogLikelihood(likelihood, model)
    return SparseMarginalLogLikelihood(likelihood, model)   # gpytorch's SGPR bound, from two M x M products


def optimiser(variant, model, likelihood, v):
    """The torch optimiser of a variant's training (``optimizer``: ``adam`` or ``lbfgs``; svgp: Adam).

    L-BFGS ends a step when the largest gradient entry (of the per-point loss, in the raw parameters) falls to
    ``gradient_tolerance`` (torch's ``tolerance_grad``, 1e-7 by default); the next step then returns at once and
    training stops on the unchanged loss (:func:`optimise_full`).
    """
    if variant == "svgp":
        return torch.optim.Adam(list(model.parameters()) + list(likelihood.parameters()), lr=v.lr)
    params = list(model.parameters())
    if v.optimizer == "lbfgs":
        return torch.optim.LBFGS(params, lr=1.0 if v.lr is None else v.lr, max_iter=20, line_search_fn="strong_wolfe",
                                 tolerance_grad=float(v.gradient_tolerance or 1e-7))
    if v.optimizer == "adam":
        return torch.optim.Adam(params, lr=v.lr)
    raise ValueError(f"unknown optimizer {v.optimizer!r}; use adam or lbfgs")


def evaluate(opt, mll, model, x, y):
    """One evaluation of training's loss (the negative objective) and its gradient; the loss tensor."""
    opt.zero_grad()
    loss = -mll(model(x), y)
    loss.backward()
    return loss


def step(opt, mll, model, x, y, evaluations=None, watch=None):
    """One optimiser step of training: :func:`evaluate`, then the update; the loss.

    L-BFGS evaluates several times in a step (each loss appended to ``evaluations``); Adam once.
    ``watch(loss)`` is called after each evaluation, at the evaluated point.
    Training (:func:`pipeline.gp.train.fit`) and the size probe (:mod:`pipeline.gp.sizing`) both call it.
    """
    def closure():
        loss = evaluate(opt, mll, model, x, y)
        if evaluations is not None:
            evaluations.append(float(loss.detach()))
        if watch is not None:
            watch(float(loss.detach()))
        return loss

    return opt.step(closure)


class _Best:
    """The optimiser's parameters at the lowest finite loss it has evaluated, to go back to when it
    meets a point where the likelihood cannot be evaluated (a NaN kernel matrix, a factor that fails)."""

    def __init__(self, params):
        self.params, self.loss = params, math.inf
        self.values = [q.detach().clone() for q in params]

    def __call__(self, loss):
        if math.isfinite(loss) and loss < self.loss:
            self.loss = loss
            self.values = [q.detach().clone() for q in self.params]

    def restore(self):
        with torch.no_grad():
            for q, v in zip(self.params, self.values):
                q.copy_(v)


def optimise_full(variant, model, likelihood, x, y, v, bar):
    """Optimise until the loss changes by less than ``tolerance`` or ``iterations`` steps; ``(losses,
    converged, stopped)``.  A step that meets a point where the likelihood is NaN or its factor fails (the
    line search of L-BFGS can propose one far out) ends training at the best point evaluated so far, with
    the reason in ``stopped``; otherwise the run is untouched (``stopped`` None)."""
    mll = objective(variant, model, likelihood, len(y))
    opt = optimiser(variant, model, likelihood, v)
    best = _Best([q for g in opt.param_groups for q in g["params"]])
    losses, converged, stopped = [], False, None
    evaluations = []  # every loss evaluation (L-BFGS evaluates several per step)
    for k in range(v.iterations):
        try:
            step(opt, mll, model, x, y, evaluations, best)
            trouble = None if math.isfinite(evaluations[-1]) else "a NaN loss"
        except (NanError, NotPSDError) as exc:
            trouble = f"{type(exc).__name__} ({str(exc).split(':')[0]})"
        if trouble is not None:
            if not math.isfinite(best.loss):
                raise FloatingPointError(f"GP training ({variant}): {trouble} before any finite loss")
            best.restore()
            stopped = f"step {k + 1}: {trouble}; kept the best point evaluated (loss {best.loss:.6g})"
            evaluations.append(best.loss)
            break
        losses.append(evaluations[-1])
        bar.set_postfix(loss=f"{losses[-1]:.4f}")
        bar.update(1)
        if len(losses) > 1 and abs(losses[-2] - losses[-1]) < v.tolerance * max(1.0, abs(losses[-1])):
            converged = True
            break
    return evaluations, converged, stopped


def optimise_svgp(model, likelihood, x, y, v, seed, bar):
    mll = objective("svgp", model, likelihood, len(y))
    opt = optimiser("svgp", model, likelihood, v)
    gen = torch.Generator().manual_seed(seed)
    batch = min(v.batch_size, len(y))
    losses = []
    for _ in range(svgp_epochs(len(y), v)):
        perm = torch.randperm(len(y), generator=gen)
        total = 0.0
        for start in range(0, len(y), batch):
            idx = perm[start:start + batch]
            loss = step(opt, mll, model, x[idx], y[idx])
            total += float(loss.detach()) * len(idx)
        losses.append(total / len(y))
        bar.set_postfix(loss=f"{losses[-1]:.4f}")
        bar.update(1)
    return losses, True
