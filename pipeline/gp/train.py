"""Fitting the GP variants: hyperparameters by maximising the (approximate) marginal likelihood."""

import logging
import math
import time
from dataclasses import dataclass, field, replace

import gpytorch
import numpy as np
import torch
from linear_operator.utils.errors import NanError, NotPSDError
from scipy.cluster.vq import kmeans2

from pipeline.gp.marginal import DenseExactMarginalLogLikelihood
from pipeline.gp.sgpr import SparseMarginalLogLikelihood
from pipeline.gp.models import build, kernel_of
from pipeline.gp.variants import svgp_epochs

#: gpytorch switches to iterative (CG/Lanczos) solves above 800 points by
#: default; sparse, svgp and every export use dense Cholesky up to this size, which
#: keeps prediction exact and reproducible.  The exact variant's training switches at
#: its own ``max_cholesky_size`` (params), above which it runs gpytorch's conjugate
#: gradients and stochastic Lanczos quadrature (:func:`linear_algebra`).
CHOLESKY_LIMIT = 100_000

log = logging.getLogger(__name__)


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


@dataclass
class TrainResult:
    model: object
    likelihood: object
    losses: list = field(default_factory=list)  # loss at every evaluation (Adam: every step/epoch)
    seconds: float = 0.0
    iterations: int = 0                          # number of loss evaluations
    converged: bool = False
    health: dict = None                          # pipeline.gp.health: the first fit's flags, a refit's, the verdict
    stopped: str = None                          # why the optimiser stopped before its tolerance or budget, if it did


def kmeans_inducing(X, M, seed):
    """Deterministic k-means++ centres of ``X`` as initial inducing points."""
    M = min(M, len(X))
    centres, _ = kmeans2(X, M, seed=np.random.default_rng(seed), minit="++")
    return centres


def start_values(y, init):
    """``{outputscale, lengthscale, noise}`` training starts from: ``init``, defaults from the target's variance."""
    var = float(np.var(y)) if len(y) > 1 else 1.0
    return {"outputscale": init.get("outputscale", var), "lengthscale": init.get("lengthscale", 5.0),
            "noise": init["noise"] if "noise" in init else max(init.get("noise_fraction", 0.1) * var, 1e-3)}


def initialise(model, likelihood, y, init):
    """The hyperparameters training starts from (:func:`start_values`; the constant mean at the target's mean)."""
    kern = kernel_of(model)
    v = start_values(y, init)
    kern.outputscale = v["outputscale"]
    kern.base_kernel.lengthscale = v["lengthscale"]
    likelihood.noise = v["noise"]
    model.mean_module.constant.data.fill_(float(np.mean(y)))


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
    training stops on the unchanged loss (:func:`_optimise_full`).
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
    Training (:func:`fit`) and the size probe (:mod:`pipeline.gp.sizing`) both call it.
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


def _optimise_full(variant, model, likelihood, x, y, v, bar):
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


def _optimise_svgp(model, likelihood, x, y, v, seed, bar):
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


def device_of(v):
    """The torch device of a variant (:attr:`GPVariant.device`); an unusable one is a ValueError."""
    name = str(v.device)
    try:
        dev = torch.device(name)
    except RuntimeError:
        raise ValueError(f"device {name!r} is not a torch device (use cpu, cuda or cuda:N)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {name!r}: this torch build sees no CUDA GPU (install a CUDA build of torch, "
                         "or set device: cpu)")
    return dev


def constrain(model, likelihood, b):
    """Hold a model's hyperparameters to the bounds ``b`` (:func:`pipeline.gp.health.bounds`): the outputscale
    below ``b["outputscale"]``, every lengthscale above ``b["lengthscale"]``, the noise above ``b["noise"]``."""
    kern = kernel_of(model)
    kern.register_constraint("raw_outputscale", gpytorch.constraints.Interval(0.0, b["outputscale"]))
    kern.base_kernel.register_constraint("raw_lengthscale", gpytorch.constraints.GreaterThan(b["lengthscale"]))
    likelihood.noise_covar.register_constraint("raw_noise", gpytorch.constraints.GreaterThan(b["noise"]))


def within(init, y, b):
    """``init`` (a variant's ``init`` params) moved inside the bounds ``b`` where it starts outside them."""
    v = start_values(y, init)
    ls, floor = v["lengthscale"], 2.0 * b["lengthscale"]
    return {**init, "outputscale": min(v["outputscale"], 0.5 * b["outputscale"]),
            "lengthscale": [max(x, floor) for x in ls] if isinstance(ls, list) else max(ls, floor),
            "noise": max(v["noise"], 2.0 * b["noise"])}


def fit(v, X, y, seed, progress=None, where=None):
    """Train one GP variant on ``(X, y)``; with health limits, check the fit and refit a degenerate one.

    With ``v.health`` (params ``gp.health``) the trained hyperparameters are checked
    (:func:`pipeline.gp.health.check`); a degenerate fit, or one whose optimiser stopped at a point where
    the likelihood could not be evaluated (``TrainResult.stopped``), is trained again from the start with its
    hyperparameters held to :func:`pipeline.gp.health.bounds` (when ``v.health.refit``, the default),
    and the second fit is checked in turn.  ``TrainResult.health`` records both: ``first`` (the
    unconstrained fit's flags), ``refit`` (whether it was refitted), ``final`` and ``degenerate``
    (the returned model's verdict).  A sound first fit is returned as it is, bit for bit.

    Parameters
    ----------
    v : GPVariant
        The variant and its settings (:mod:`pipeline.gp.settings`): kernel, initial values, optimiser,
        inducing points, mini-batches, the torch ``device`` training runs on (the returned model is on the
        CPU) and the health limits (``None``: not checked).
    X : ndarray, shape (n, 2)
    y : ndarray, shape (n,)
    seed : int
    progress : callable, optional
        ``progress(total=..., desc=...)`` returning a tqdm-like bar.
    where : str, optional
        What trains it (``train_gp@exact``, ``plant_models lodo/D0/plant``): names the model in the warning
        of a fit that stopped at a NaN.

    Returns
    -------
    TrainResult
    """
    def warn(res, which):
        if res.stopped:
            log.warning("%s: the %s %s fit (%d points) stopped at %s", where or "GP training", which, variant,
                        len(y), res.stopped)

    variant, health = v.name, v.health
    res = _fit_once(v, X, y, seed, progress)
    warn(res, "first")
    if health is None:
        return res
    from pipeline.gp.health import bounds, check

    first = check(hyperparameters(res.model, res.likelihood), X, y, health)
    record = {"first": first.to_dict(), "refit": False, "final": first.to_dict(), "degenerate": first.degenerate}
    if res.stopped:
        record["first_stopped"] = res.stopped
    if (first.degenerate or res.stopped) and health.refit:   # a stopped fit is no optimum either
        b = bounds(X, y, health)
        again = _fit_once(replace(v, init=within(v.init, y, b)), X, y, seed, progress, b)
        warn(again, "bounded")
        final = check(hyperparameters(again.model, again.likelihood), X, y, health)
        record.update(refit=True, final=final.to_dict(), degenerate=final.degenerate, bounds=b,
                      first_seconds=res.seconds)
        if again.stopped:
            record["refit_stopped"] = again.stopped
        again.seconds += res.seconds
        res = again
    res.health = record
    return res


def _fit_once(v, X, y, seed, progress=None, constraints=None):
    """:func:`fit`'s training, once; ``constraints``: the bounds of :func:`constrain`."""
    variant = v.name
    torch.manual_seed(seed)
    dev = device_of(v)
    x_t = torch.tensor(X, dtype=torch.float64, device=dev)
    y_t = torch.tensor(y, dtype=torch.float64, device=dev)
    inducing = None
    if variant in ("sparse", "svgp"):
        inducing = torch.as_tensor(kmeans_inducing(X, v.num_inducing, seed), dtype=torch.float64, device=dev)
    model, likelihood = build(variant, x_t, y_t, ard=v.ard, inducing=inducing)
    model, likelihood = model.to(dev), likelihood.to(dev)
    if constraints is not None:
        constrain(model, likelihood, constraints)
    initialise(model, likelihood, y, v.init)
    model.train()
    likelihood.train()
    total = svgp_epochs(len(y), v) if variant == "svgp" else v.iterations
    bar = progress(total=total, desc=f"train {variant}", unit="it") if progress else _NullBar()
    t0 = time.perf_counter()
    stopped = None
    if variant == "svgp":
        with gpytorch.settings.max_cholesky_size(CHOLESKY_LIMIT):
            losses, converged = _optimise_svgp(model, likelihood, x_t, y_t, v, seed, bar)
    elif variant == "exact":
        # the objective's LAPACK calls (pipeline/gp/marginal.py) on as many threads as torch's: the fit's last bits
        # depend on the thread count, as torch's own factorisations do, and on nothing else
        from threadpoolctl import threadpool_limits

        with linear_algebra(v), threadpool_limits(limits=torch.get_num_threads(), user_api="blas"):
            losses, converged, stopped = _optimise_full(variant, model, likelihood, x_t, y_t, v, bar)
    else:
        with gpytorch.settings.max_cholesky_size(CHOLESKY_LIMIT):
            losses, converged, stopped = _optimise_full(variant, model, likelihood, x_t, y_t, v, bar)
    seconds = time.perf_counter() - t0
    bar.close()
    if dev.type != "cpu":
        model, likelihood = model.cpu(), likelihood.cpu()
        if variant != "svgp":   # exact/sparse keep their training data inside the model
            model.set_train_data(x_t.cpu(), y_t.cpu(), strict=False)
    model.eval()
    likelihood.eval()
    return TrainResult(model, likelihood, losses, seconds, len(losses), converged, stopped=stopped)


class _NullBar:
    def set_postfix(self, **_):
        pass

    def update(self, _):
        pass

    def close(self):
        pass


def hyperparameters(model, likelihood):
    """Trained hyperparameters as plain floats (lengthscale a list under ARD)."""
    kern = kernel_of(model)
    ls = kern.base_kernel.lengthscale.detach().numpy().ravel().tolist()
    return {"outputscale": float(kern.outputscale.detach()), "lengthscale": ls, "noise": float(likelihood.noise.detach()),
            "mean_constant": float(model.mean_module.constant.detach())}
