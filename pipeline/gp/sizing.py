"""What a GP costs before it is trained: memory and time from N, M and this machine, and a subset that fits.

Memory follows from the shapes gpytorch materialises during one loss-and-gradient
evaluation (of this toolkit's models; ``tests/test_gp_sizing.py`` checks it
against the allocation of a real evaluation): an exact GP holds about
:data:`DENSE_COPIES` ``N x N`` float64 matrices with dense Cholesky (kernel,
its factor, the autograd buffers of the distances and of the exponential) and
:data:`CG_COPIES` with conjugate gradients; SGPR holds about
:data:`INDUCING_COPIES` ``N x M`` matrices; SVGP one mini-batch's.  Time is
measured, not assumed: one optimiser step is timed on three small subsets of
the real data and extrapolated with the path's complexity (a fixed cost plus
``N^2`` and ``N^3`` terms dense, ``N`` and ``N^2`` CG, ``N`` SGPR; SVGP a
mini-batch step times the batches of an epoch).

The size is known before anything is paid for, so a stage can print it on
one line and refuse a configuration that cannot fit (:func:`check`), and the
exact GP can train on a deterministic subset (:func:`stratified_subset`).
"""

import time
from dataclasses import dataclass, replace

import numpy as np

from pipeline.gp.variants import VARIANTS, svgp_epochs  # noqa: F401  (VARIANTS: the variants sized here)
from pipeline.gp.memory import (CG_COPIES, DENSE_COPIES, LBFGS_EVALUATIONS, PROCESS_BYTES, available_bytes,  # noqa: F401
                                budget_bytes, exact_path, exported_bytes, gib, training_bytes)


class TooLarge(Exception):
    """A configuration that would not fit in the memory budget; the message has the numbers and what to change."""


@dataclass
class Estimate:
    """What training one GP variant will cost, before it starts."""

    variant: str
    n: int                   # points it will train on
    n_available: int         # points the data has
    m: int                   # inducing points (0 for exact)
    path: str                # cholesky | cg | SGPR | mini-batches of B
    peak_bytes: float
    seconds_per_step: float  # one optimiser step (exact, sparse) or epoch (svgp)
    steps: int
    evaluations_per_step: int = 1

    @property
    def seconds_typical(self):
        """Every step costs about one evaluation (L-BFGS usually accepts its first point, and stops early)."""
        return self.seconds_per_step * self.steps

    @property
    def seconds_at_most(self):
        return self.seconds_per_step * self.steps * self.evaluations_per_step

    def line(self, budget=None):
        """One line for the log: points, path, memory (against the budget) and time."""
        pts = f"{self.n:,} points" + (f" (a subset of {self.n_available:,})" if self.n < self.n_available else "")
        if self.m:
            pts += f", {self.m} inducing"
        pts += f" ({self.path})"
        mem = f"peak memory about {gib(self.peak_bytes):.2f} GiB"
        if budget is not None:
            mem += f" of a {gib(budget):.1f} GiB budget"
        if np.isnan(self.seconds_per_step):
            return f"{self.variant}: {pts}; {mem}"
        t = f"about {_duration(self.seconds_typical)}"
        if self.seconds_at_most > 1.5 * self.seconds_typical:
            t += f" (at most {_duration(self.seconds_at_most)})"
        return f"{self.variant}: {pts}; {mem}; training {t}"

    def to_dict(self):
        return {"variant": self.variant, "n": self.n, "n_available": self.n_available, "m": self.m, "path": self.path,
                "peak_bytes": self.peak_bytes, "seconds_per_step": self.seconds_per_step, "steps": self.steps,
                "seconds_typical": self.seconds_typical, "seconds_at_most": self.seconds_at_most}


def _duration(seconds):
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"





def _time_step(v, X, y, seed, n, path=None):
    """Wall seconds of one optimiser step of ``variant`` on ``n`` rows spread over ``X`` (SVGP: one mini-batch).

    The step is training's own (:func:`pipeline.gp.optimise.step` with the variant's objective and
    optimiser); for L-BFGS one of its evaluations (:func:`pipeline.gp.optimise.evaluate`; a step makes
    several, counted by ``LBFGS_EVALUATIONS``).  ``path`` ``cg`` times the conjugate-gradient path even at a size where
    the variant's ``max_cholesky_size`` would choose dense Cholesky.
    """
    import gpytorch
    import torch

    from pipeline.gp import optimise, train
    from pipeline.gp.models import build

    variant = v.name
    idx = np.linspace(0, len(X) - 1, n).astype(int)
    x_t = torch.tensor(X[idx], dtype=torch.float64)
    y_t = torch.tensor(y[idx], dtype=torch.float64)
    inducing = None
    if variant != "exact":
        inducing = torch.as_tensor(train.kmeans_inducing(X[idx], v.num_inducing, seed), dtype=torch.float64)
    model, likelihood = build(variant, x_t, y_t, ard=v.ard, inducing=inducing)
    train.initialise(model, likelihood, y, v.init)   # the conditioning training starts from
    model.train()
    likelihood.train()
    mll = optimise.objective(variant, model, likelihood, len(X))
    lbfgs = variant != "svgp" and v.optimizer == "lbfgs"
    opt = optimise.optimiser(variant, model, likelihood, v)
    timed = optimise.evaluate if lbfgs else optimise.step   # L-BFGS: one of the evaluations its step makes
    if variant == "exact":
        settings = optimise.linear_algebra(replace(v, max_cholesky_size=0) if path == "cg" else v)
    else:
        settings = gpytorch.settings.max_cholesky_size(optimise.CHOLESKY_LIMIT)
    times = []
    with settings:
        for _ in range(5):   # the first step pays one-off set-up; the least of the others resists a busy machine
            t0 = time.perf_counter()
            timed(opt, mll, model, x_t, y_t)
            times.append(time.perf_counter() - t0)
    return min(times[1:])


def _fit_growth(sizes, seconds, powers):
    """Non-negative least squares of ``seconds ~ sum_k c_k n^powers[k]``; a function of ``n``."""
    from scipy.optimize import nnls

    A = np.array([[float(n) ** k for k in powers] for n in sizes])
    scale = A.max(axis=0)
    coef, _ = nnls(A / scale, np.asarray(seconds, dtype=float))
    coef = coef / scale
    return lambda n: float(sum(c * float(n) ** k for c, k in zip(coef, powers)))


def estimate(v, X, y, seed=0, n_available=None, probe=(500, 1000, 2000), timed=True):
    """Memory and time of training the variant ``v`` on ``(X, y)``, from timed probes.

    Parameters
    ----------
    v : GPVariant
        The variant and its settings (``max_cholesky_size`` for exact, ``num_inducing``, ``batch_size``, ...).
    X, y : ndarray
        The points it will train on.
    n_available : int, optional
        Points the data has, when ``X`` is a subset of them.
    probe : tuple of int
        Subset sizes whose optimiser steps are timed (a few seconds together at most).
    timed : bool
        ``False`` skips the timing (memory only, instantly; ``seconds_per_step`` is NaN).

    Returns
    -------
    Estimate
    """
    variant = v.name
    n, d = X.shape
    n_available = n if n_available is None else n_available
    if variant == "exact":
        path = exact_path(n, v.max_cholesky_size)
        peak = training_bytes("exact", n, d, path=path)
        m, steps, per = 0, v.iterations, LBFGS_EVALUATIONS if v.optimizer == "lbfgs" else 1
    elif variant == "sparse":
        path, m = "SGPR", min(v.num_inducing, n)
        peak, steps, per = training_bytes("sparse", n, d, m=m), v.iterations, 1
    elif variant == "svgp":
        path, m = f"mini-batches of {min(v.batch_size, n)}", min(v.num_inducing, n)
        peak, steps, per = training_bytes("svgp", n, d, m=m, batch=v.batch_size), svgp_epochs(n, v), 1
    else:
        raise ValueError(f"unknown GP variant {variant!r}")
    if not timed:
        return Estimate(variant, n, n_available, m, path, peak, float("nan"), steps, per)
    if variant == "svgp":
        b = min(v.batch_size, n)
        seconds = _time_step(v, X, y, seed, b) * int(np.ceil(n / b))
    else:
        sizes = sorted({min(k, n) for k in probe})
        times = [_time_step(v, X, y, seed, k, path) for k in sizes]
        powers = {"cholesky": (0, 2, 3), "cg": (0, 1, 2)}.get(path, (0, 1))[:len(sizes)]
        seconds = _fit_growth(sizes, times, powers)(n)
    return Estimate(variant, n, n_available, m, path, peak, seconds, steps, per)


def check(est, budget, knobs):
    """Raise :class:`TooLarge` when ``est`` needs more than ``budget`` bytes; ``knobs`` names the params to change."""
    if est.peak_bytes > budget:
        raise TooLarge(f"{est.variant} on {est.n:,} points ({est.path}) needs about {gib(est.peak_bytes):.1f} GiB, "
                       f"the budget is {gib(budget):.1f} GiB; {knobs}")


def max_points_within(budget, d=2, path="cholesky"):
    """The largest exact-GP training set whose peak fits in ``budget`` bytes."""
    room = max(budget - PROCESS_BYTES, 0.0)
    n = int(np.sqrt(room / (8.0 * (DENSE_COPIES if path == "cholesky" else CG_COPIES))))
    while n > 0 and training_bytes("exact", n, d, path=path) > budget:   # the small-N regime and the data itself
        n = int(n * 0.99) if n > 100 else n - 1
    return n


#: the inverse golden ratio: run r's place in its stretches, frac((r + 1) GOLDEN), spreads the runs' places evenly
GOLDEN = (5 ** 0.5 - 1) / 2


def stratified_subset(run_ids, max_points):
    """Indices of at most ``max_points`` rows, the same share of every run, evenly spaced within each run.

    Deterministic (no random numbers): a run with ``n_r`` of the ``N`` rows keeps
    ``round(max_points n_r / N)`` of them (largest remainders, so the total is
    exactly ``max_points``): one row of each of that many equal stretches, at the
    same place within every stretch of a run and at a different place in each run
    (run ``r``'s place is the fractional part of ``(r + 1)`` times the golden ratio's
    inverse).  The places differ because runs of one scenario share their time axis:
    rows at the same times of every run (the stretches' middles, as before issue 23)
    put twins of each driver's rows in the other drivers' runs, which a GP fitted to
    the subset learns to interpolate and then fails between them (on the 100-driver
    set its leave-drivers-out RMSE on the subset's rows was a third of that on all the
    held-out drivers' rows: docs/benchmarks.md, "Measured once").

    Parameters
    ----------
    run_ids : array-like
        The run of every row, in row order.
    max_points : int or None
        ``None`` (or at least the number of rows) keeps every row.

    Returns
    -------
    ndarray of int
        Sorted row indices.

    Examples
    --------
    >>> stratified_subset(["a"] * 6 + ["b"] * 3, 3).tolist()
    [1, 4, 6]
    """
    run_ids = np.asarray(run_ids)
    n = len(run_ids)
    if max_points is None or max_points >= n:
        return np.arange(n)
    names, inverse = np.unique(run_ids, return_inverse=True)
    counts = np.bincount(inverse)
    share = max_points * counts / n
    keep = np.floor(share).astype(int)
    order = np.argsort(-(share - keep), kind="stable")
    keep[order[: max_points - keep.sum()]] += 1
    picked = []
    for r, k in enumerate(keep):
        rows = np.flatnonzero(inverse == r)
        if k:
            place = ((r + 1) * GOLDEN) % 1.0                  # where in each of the k equal stretches, per run
            picked.append(rows[np.minimum(((np.arange(k) + place) * len(rows) / k).astype(int), len(rows) - 1)])
    return np.sort(np.concatenate(picked)) if picked else np.array([], dtype=int)


def knobs(variant, budget, path="cholesky"):
    """The params that make ``variant`` fit in ``budget`` bytes, as advice."""
    if variant == "exact":
        fits = max_points_within(budget, path=path)
        if fits < 100:
            return f"raise resources.memory_gb (one process alone needs about {gib(PROCESS_BYTES):.2f} GiB)"
        return (f"set gp.exact.max_points to at most {fits:,} (a stratified subset; "
                "sparse and svgp still use every point) or raise resources.memory_gb")
    if variant == "sparse":
        return "lower gp.sparse.num_inducing, raise gp_data.subsample or raise resources.memory_gb"
    return "lower gp.svgp.batch_size or gp.svgp.num_inducing, or raise resources.memory_gb"


def plan(v, X, y, run_ids, budget, seed=0, timed=True):
    """How ``variant`` trains here: the rows it uses and what that costs, or :class:`TooLarge` before any cost.

    The exact variant keeps :func:`stratified_subset` of ``v.max_points`` rows
    (every row when it is ``None``); sparse and svgp keep all.  The memory check
    runs first and takes no time, so a configuration that cannot fit is refused
    at once; only then are the evaluations timed.

    Returns
    -------
    index : ndarray of int
        Rows of ``X`` to train on.
    estimate : Estimate
    """
    variant = v.name
    index = stratified_subset(run_ids, v.max_points) if variant == "exact" else np.arange(len(y))
    Xs, ys = X[index], y[index]
    est = estimate(v, Xs, ys, seed, n_available=len(y), timed=False)
    check(est, budget, knobs(variant, budget, est.path))
    return index, estimate(v, Xs, ys, seed, n_available=len(y)) if timed else est
