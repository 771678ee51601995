"""Memory of a GP from its shapes: training peaks, exported predictors, and the machine's budget.

The counts are what gpytorch materialises during one loss-and-gradient
evaluation of this toolkit's models (``tests/test_gp_sizing.py`` checks them
against a measured evaluation).  No torch here: the Monte-Carlo engine uses
these formulas without importing the training code.
"""

import os

from pipeline.common.peak import proc_kib

#: ``N x N`` float64 matrices alive at the peak of exact-GP training with dense Cholesky: the kernel,
#: its factor and the autograd buffers of the distances and the exponential, taken at the top of what a
#: whole training and export allocates.  Below :data:`SMALL_N` the allocator's share is larger and varies
#: from run to run, so small problems use :data:`DENSE_COPIES_SMALL`.  ``tests/test_gp_sizing.py`` checks
#: both against a measured evaluation; ``bench_gp`` records estimate and measurement side by side.
DENSE_COPIES = 11.0
DENSE_COPIES_SMALL = 25.0
SMALL_N = 2500
#: the same with gpytorch's conjugate gradients and Lanczos (no factor is held).
CG_COPIES = 6.5
#: ``N x M`` float64 matrices alive at the peak of one SGPR evaluation.
INDUCING_COPIES = 12.0
#: what one Python process with torch, gpytorch and the data loaded holds, with a margin for mlflow.
PROCESS_BYTES = 400e6
#: L-BFGS evaluates the loss at most this many times per optimiser step (``max_iter`` of the optimiser).
LBFGS_EVALUATIONS = 20


def gib(n_bytes):
    return n_bytes / 2 ** 30


def available_bytes():
    """Memory this machine can give now: ``MemAvailable`` of ``/proc/meminfo`` (physical memory elsewhere)."""
    kib = proc_kib("/proc/meminfo", "MemAvailable")
    if kib is not None:
        return kib * 1024
    return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def budget_bytes(memory_gb, fraction=0.8):
    """The memory budget of ``resources.memory_gb``: a number of GiB, or ``auto`` (``fraction`` of what is available)."""
    if memory_gb in (None, "auto"):
        return fraction * available_bytes()
    value = float(memory_gb)
    if value <= 0:
        raise ValueError(f"resources.memory_gb = {memory_gb!r}; use a positive number of GiB or auto")
    return value * 2 ** 30


def exact_path(n, max_cholesky_size):
    """``cholesky`` up to ``max_cholesky_size`` points, ``cg`` (conjugate gradients + Lanczos) above."""
    return "cholesky" if n <= max_cholesky_size else "cg"


def training_bytes(variant, n, d=2, m=0, batch=0, path="cholesky"):
    """Peak bytes of training one GP variant on ``n`` points (the process included).

    Parameters
    ----------
    variant : {"exact", "sparse", "svgp"}
    n : int
        Training points.
    d : int
        Input dimension.
    m : int
        Inducing points (sparse, svgp).
    batch : int
        Mini-batch (svgp).
    path : {"cholesky", "cg"}
        Exact GP's linear algebra (:func:`exact_path`).

    Examples
    --------
    >>> round(gib(training_bytes("exact", 14_419)), 1)   # above what was seen (docs/benchmarks.md, "Measured once")
    17.4
    """
    data = 8.0 * n * (d + 1) * 4
    if variant == "exact":
        copies = CG_COPIES if path == "cg" else DENSE_COPIES if n > SMALL_N else DENSE_COPIES_SMALL
        return PROCESS_BYTES + data + copies * 8.0 * n * n
    if variant == "sparse":
        return PROCESS_BYTES + data + INDUCING_COPIES * 8.0 * n * m + 20 * 8.0 * m * m
    if variant == "svgp":
        return PROCESS_BYTES + data + INDUCING_COPIES * 8.0 * min(batch, n) * m + 20 * 8.0 * m * m
    raise ValueError(f"unknown GP variant {variant!r}")


def exported_bytes(variant, n, d=2, m=0):
    """Bytes of a loaded exported GP (:class:`pipeline.gp.portable.PortableGP`): ``N x N`` for exact, ``M x M`` else."""
    if variant == "exact":
        return 8.0 * n * n + 8.0 * n * (d + 1)
    return 8.0 * m * m + 8.0 * m * (d + 1)
