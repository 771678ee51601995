"""A GP trained inside a stage: its rows, its size on one log line, and the refusal of what cannot fit.

Shared by ``train_gp`` and ``plant_models`` so that every GP the study trains is
sized the same way (:mod:`pipeline.gp.sizing`) against ``resources.memory_gb``.
"""

import logging

from pipeline.common.errors import PipelineError
from pipeline.gp import sizing
from pipeline.gp.discrepancy import training_arrays
from pipeline.gp.health import resolution

log = logging.getLogger(__name__)


def planned(variant, frame, p, memory_gb, seed, where, timed=True, level=logging.INFO, knob=None):
    """The training rows of ``variant`` in ``frame`` (exact: ``max_points`` subset) and their size estimate.

    Parameters
    ----------
    variant : {"exact", "sparse", "svgp"}
    frame : DataFrame
        A discrepancy table (:func:`pipeline.gp.discrepancy.discrepancy_frame`).
    p : dict
        The variant's params section.
    memory_gb : float or "auto"
        ``resources.memory_gb``: the memory budget (:func:`pipeline.gp.sizing.budget_bytes`).
    seed : int
        Seeds the stratified subset.
    where : str
        What trains it, for the log line and the error (``train_gp@exact``).
    timed : bool
        Time two small evaluations to estimate the training time (under a second or two).
    level : int or None
        Logging level of the size line (``None``: not logged).
    knob : str, optional
        The params key that set ``p["max_points"]``, named in the subset line (default ``gp.<variant>.max_points``).

    Returns
    -------
    X, y : ndarray
        The rows to train on.
    index : ndarray of int
        Their positions among the frame's training rows.
    estimate : pipeline.gp.sizing.Estimate

    Raises
    ------
    PipelineError
        The configuration needs more than the budget (before anything is trained or written).
    """
    X, y = training_arrays(frame)
    run_ids = frame[frame.train_sample].run_id.to_numpy()
    try:
        budget = sizing.budget_bytes(memory_gb)
        index, est = sizing.plan(variant, X, y, run_ids, p, budget, seed=seed, timed=timed)
    except sizing.TooLarge as e:
        raise PipelineError(f"{where}: {e}") from None
    except ValueError as e:
        raise PipelineError(f"params.yaml: {e}") from None
    if level is not None:
        log.log(level, "%s: %s", where, est.line(budget))
    if est.n < est.n_available and level is not None:
        log.log(level, "%s: trains on a stratified subset of %d of %d points (%s)", where, est.n,
                 est.n_available, knob or f"gp.{variant}.max_points")
    return X[index], y[index], index, est


def health_limits(health, X_all):
    """Params ``gp.health`` (``health``) with the inputs' resolution measured on every training row ``X_all`` (in
    run order), so that an exact GP on a subset gets the data's lengthscale floor, not its subset's
    (:mod:`pipeline.gp.health`)."""
    return {**health, "resolution": resolution(X_all)}
