"""The GP variants and the svgp variant's training schedule (torch-free: sizing and refusing import no torch)."""

#: exact GP regression, the sparse (inducing-point) GP and the stochastic variational GP
VARIANTS = ("exact", "sparse", "svgp")


def svgp_epochs(n, v):
    """Epochs the svgp variant runs on ``n`` rows: ``epochs``, fewer when that would exceed ``max_steps``.

    ``max_steps`` (optional; ``None`` = no cap) bounds the mini-batch steps in total, so
    that a large dataset costs a bounded time (whole epochs, at least one).

    Examples
    --------
    >>> from pipeline.gp.settings import GPVariant
    >>> v = GPVariant.of("svgp", {"epochs": 60, "batch_size": 256, "max_steps": 6000})
    >>> svgp_epochs(2155, v)
    60
    >>> svgp_epochs(97200, v)
    15
    """
    batches = -(-n // min(v.batch_size, n))
    cap = v.max_steps
    return v.epochs if cap is None else max(1, min(v.epochs, int(cap) // batches))
