"""Fitting the GP variants: hyperparameters by maximising the (approximate) marginal likelihood.

The model built and started (:func:`initialise`), trained by the loops of :mod:`pipeline.gp.optimise`, checked
for degeneracy and refitted within bounds where it is (:func:`fit`).
"""

import logging
import time
from dataclasses import dataclass, field, replace

import gpytorch
import numpy as np
import torch
from scipy.cluster.vq import kmeans2

from pipeline.gp.models import build, kernel_of
from pipeline.gp.optimise import CHOLESKY_LIMIT, linear_algebra, optimise_full, optimise_svgp
from pipeline.gp.variants import svgp_epochs

log = logging.getLogger(__name__)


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
            losses, converged = optimise_svgp(model, likelihood, x_t, y_t, v, seed, bar)
    elif variant == "exact":
        # the objective's LAPACK calls (pipeline/gp/marginal.py) on as many threads as torch's: the fit's last bits
        # depend on the thread count, as torch's own factorisations do, and on nothing else
        from threadpoolctl import threadpool_limits

        with linear_algebra(v), threadpool_limits(limits=torch.get_num_threads(), user_api="blas"):
            losses, converged, stopped = optimise_full(variant, model, likelihood, x_t, y_t, v, bar)
    else:
        with gpytorch.settings.max_cholesky_size(CHOLESKY_LIMIT):
            losses, converged, stopped = optimise_full(variant, model, likelihood, x_t, y_t, v, bar)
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
