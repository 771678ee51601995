"""A GP variant's settings (params.yaml ``gp.<variant>``, ``gp.health``, ``resources.memory_gb``) as one record.

Mirrors :mod:`pipeline.mpc.settings`: :meth:`GPVariant.from_params` is called once, at a stage's edge, and the
record goes down to training (:func:`pipeline.gp.train.fit`), sizing (:func:`pipeline.gp.sizing.plan`) and
the stages' task records (``plant_models``' jobs).  A field left out of the section keeps the default the
code had for it, so a section written for an older version trains as it did.
"""

from dataclasses import dataclass, field, fields, replace

from pipeline.common.errors import PipelineError
from pipeline.gp.variants import VARIANTS


@dataclass(frozen=True)
class HealthLimits:
    """When a fit is degenerate (params ``gp.health``; :mod:`pipeline.gp.health`).

    ``resolution``: the inputs' resolution when it was measured on more rows than a fit trains on (an exact
    GP's subset), ``None``: measured on the fit's own inputs.
    """

    max_outputscale_ratio: float = 10.0
    min_lengthscale_ratio: float = 1.0
    min_noise_ratio: float = 0.01
    refit: bool = True
    resolution: float = None

    @classmethod
    def of(cls, section):
        """From a ``gp.health`` section (unknown keys refused)."""
        return _build(cls, dict(section or {}), "gp.health")


@dataclass(frozen=True)
class GPVariant:
    """How one GP variant trains (params.yaml ``gp.<variant>``).

    Attributes
    ----------
    name : {"exact", "sparse", "svgp"}
    ard : bool
        One lengthscale per input (otherwise the paper's isotropic SE kernel, eq. 5).
    optimizer : {"adam", "lbfgs"}
        Exact and sparse; svgp trains by Adam on mini-batches.
    lr : float or None
        The optimiser's step (L-BFGS: 1.0 when ``None``).
    iterations : int or None
        Optimiser steps at most (exact, sparse).
    tolerance : float or None
        Stop when the loss changes less than this (relative) between two steps; 0: take every step.
    gradient_tolerance : float or None
        L-BFGS ends a step when the largest gradient entry falls to it (torch's default 1e-7 when ``None``).
    init : dict
        The initial hyperparameters (:func:`pipeline.gp.train.initialise`).
    num_inducing : int or None
        Inducing points (sparse, svgp).
    epochs, batch_size, max_steps : int or None
        svgp's mini-batch training (:func:`pipeline.gp.variants.svgp_epochs`).
    device : str
        The torch device of training.
    max_points : int or None
        The exact GP's stratified subset (``None``: every row).
    max_cholesky_size, cg_tolerance, max_preconditioner_size, num_trace_samples, lanczos_iterations
        The exact GP's linear algebra (:func:`pipeline.gp.optimise.linear_algebra`).
    health : HealthLimits or None
        ``gp.health``: a fit is checked for degeneracy and refitted (:func:`pipeline.gp.train.fit`);
        ``None``: not checked.
    memory_gb : float or "auto"
        ``resources.memory_gb``: the budget a fit is sized against (:func:`pipeline.gp.sizing.budget_bytes`).
    section : dict
        The ``gp.<variant>`` section as read, for the records that store it (``model.json``, MLflow).
    """

    name: str
    ard: bool = False
    optimizer: str = "adam"
    lr: float = None
    iterations: int = None
    tolerance: float = None
    gradient_tolerance: float = None
    init: dict = field(default_factory=dict)
    num_inducing: int = None
    epochs: int = None
    batch_size: int = None
    max_steps: int = None
    device: str = "cpu"
    max_points: int = None
    max_cholesky_size: int = 100_000
    cg_tolerance: float = 0.001
    max_preconditioner_size: int = 0
    num_trace_samples: int = 30
    lanczos_iterations: int = 50
    health: HealthLimits = None
    memory_gb: object = "auto"
    section: dict = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def from_params(cls, params, variant):
        """``gp.<variant>`` with ``gp.health`` and ``resources.memory_gb`` of the params file."""
        from pipeline.common import config

        if variant not in VARIANTS:
            raise PipelineError(f"unknown GP variant {variant!r}; use one of {', '.join(VARIANTS)}")
        return cls.of(variant, config.section(params, "gp", variant),
                      health=config.section(params, "gp", "health"),
                      memory_gb=config.section(params, "resources", "memory_gb"))

    @classmethod
    def of(cls, variant, section, health=None, memory_gb="auto"):
        """From a variant's section (a dict as in params.yaml; unknown keys refused), with ``health`` a
        ``gp.health`` section or :class:`HealthLimits` (``None``: fits not checked)."""
        section = dict(section or {})
        if health is not None and not isinstance(health, HealthLimits):
            health = HealthLimits.of(health)
        return _build(cls, {**section, "init": dict(section.get("init") or {})}, f"gp.{variant}", name=variant,
                      health=health, memory_gb=memory_gb, section=section)

    def warm_started(self, start, steps, gradient_tolerance=None, every_step=False):
        """The same variant started at the hyperparameters ``start`` (outputscale, noise, lengthscale (list)),
        for at most ``steps`` steps; ``gradient_tolerance`` replaces the L-BFGS rule when given, and
        ``every_step`` takes all of them (no stop on the loss's change)."""
        init = {"outputscale": start["outputscale"], "noise": start["noise"],
                "lengthscale": float(start["lengthscale"][0]) if not self.ard else list(start["lengthscale"])}
        out = replace(self, iterations=int(steps), init=init)
        if gradient_tolerance:
            out = replace(out, gradient_tolerance=float(gradient_tolerance))
        if every_step:
            out = replace(out, tolerance=0.0)
        return out


def _build(cls, values, where, /, **fixed):
    """``cls`` from a params section's ``values`` and the fields its caller sets (``fixed``, which the section may
    not set); a key that is not a settable field is a one-line error naming ``where``."""
    from pipeline.common import config

    config.refuse_unknown(values, {f.name for f in fields(cls)} - set(fixed), where)
    return cls(**values, **fixed)
