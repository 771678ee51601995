"""The GP variants and the svgp variant's training schedule (torch-free: sizing and refusing import no torch)."""

#: exact GP regression, the sparse (inducing-point) GP and the stochastic variational GP
VARIANTS = ("exact", "sparse", "svgp")


def svgp_epochs(n, p):
    """Epochs the svgp variant runs on ``n`` rows: ``epochs``, fewer when that would exceed ``max_steps``.

    ``max_steps`` (optional; ``None`` = no cap) bounds the mini-batch steps in total, so
    that a large dataset costs a bounded time (whole epochs, at least one).

    Examples
    --------
    >>> svgp_epochs(2155, {"epochs": 60, "batch_size": 256, "max_steps": 6000})
    60
    >>> svgp_epochs(97200, {"epochs": 60, "batch_size": 256, "max_steps": 6000})
    15
    """
    batches = -(-n // min(p["batch_size"], n))
    cap = p.get("max_steps")
    return p["epochs"] if cap is None else max(1, min(p["epochs"], int(cap) // batches))
