"""A GP trained inside a stage: its rows, its size on one log line, the refusal of what cannot fit, and the
``plant_models`` stage's training tasks.

:func:`planned` is shared by ``train_gp`` and ``plant_models`` so that every GP the study trains is
sized the same way (:mod:`pipeline.gp.sizing`) against ``resources.memory_gb``.  :func:`train_job` trains one
:class:`pipeline.study.plant_jobs.Job` on one thread, in a worker of the stage's pool or in its own process.
"""

import logging
from dataclasses import replace

from pipeline.common import config
from pipeline.common.errors import PipelineError
from pipeline.common.peak import settle, trim
from pipeline.gp import sizing
from pipeline.gp.discrepancy import discrepancy_frame, training_arrays
from pipeline.gp.health import resolution
from pipeline.study.artifacts import load_arx, load_gp, load_spacing

log = logging.getLogger(__name__)


def planned(v, frame, seed, where, timed=True, level=logging.INFO, knob=None):
    """The training rows of the variant ``v`` in ``frame`` (exact: ``max_points`` subset) and their size estimate.

    Parameters
    ----------
    v : GPVariant
        The variant's settings, with ``memory_gb`` (``resources.memory_gb``): the memory budget
        (:func:`pipeline.gp.sizing.budget_bytes`).
    frame : DataFrame
        A discrepancy table (:func:`pipeline.gp.discrepancy.discrepancy_frame`).
    seed : int
        Seeds the stratified subset.
    where : str
        What trains it, for the log line and the error (``train_gp@exact``).
    timed : bool
        Time two small evaluations to estimate the training time (under a second or two).
    level : int or None
        Logging level of the size line (``None``: not logged).
    knob : str, optional
        The params key that set ``v.max_points``, named in the subset line (default ``gp.<variant>.max_points``).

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
        budget = sizing.budget_bytes(v.memory_gb)
        index, est = sizing.plan(v, X, y, run_ids, budget, seed=seed, timed=timed)
    except sizing.TooLarge as e:
        raise PipelineError(f"{where}: {e}") from None
    except ValueError as e:
        raise PipelineError(f"params.yaml: {e}") from None
    if level is not None:
        log.log(level, "%s: %s", where, est.line(budget))
    if est.n < est.n_available and level is not None:
        log.log(level, "%s: trains on a stratified subset of %d of %d points (%s)", where, est.n,
                 est.n_available, knob or f"gp.{v.name}.max_points")
    return X[index], y[index], index, est


def with_resolution(v, X_all):
    """The variant ``v`` with its health limits' inputs' resolution measured on every training row ``X_all`` (in
    run order), so that an exact GP on a subset gets the data's lengthscale floor, not its subset's
    (:mod:`pipeline.gp.health`)."""
    return replace(v, health=replace(v.health, resolution=resolution(X_all)))


def hv_model(source, training):
    """``(arx, free_run, spacing)`` of a job's source: an ``hv_model.arx_source`` value or ``spacing:...``.

    A spacing source (:func:`pipeline.study.artifacts.load_spacing`) gives its ARX, the free run of a list of
    runs (side by side) that integrates the HV's position from each run's first logged one, and the discrete
    model (``training``: :class:`pipeline.study.plant_jobs.Training`, its sample time and Pade order).
    """
    if not str(source).startswith("spacing:"):
        return load_arx(source), None, None
    dt = training.sample_time
    model = load_spacing(source, dt, training.pade_order)

    def free_run(groups):
        return model.free_runs([(g.v_leader.to_numpy(), g.p_leader.to_numpy(), float(g.p_follower.iloc[0]))
                                for g in groups], dt)

    return model.arx, free_run, model


def discrepancies(runs, source, training, all_splits):
    """The eq. (10) discrepancy table of ``runs`` against the model ``source`` (every split as training with
    ``all_splits``); with ``source`` None the same rows without a model's free run (enough to size the GP)."""
    table = runs.assign(split="train") if all_splits else runs
    arx, free_run, _ = hv_model(source, training) if source is not None else (None, None, None)
    return discrepancy_frame(table, arx, subsample=training.subsample, offset=training.offset, free_run=free_run)


def tabulated(gp, form):
    """``(grid, error)`` of a plant GP under ``montecarlo.plant_gp`` (``form``; :func:`pipeline.gp.grid.tabulate_within`)."""
    from pipeline.gp.grid import tabulate_within

    return tabulate_within(gp, spacing=form.spacing, margin=form.margin, tolerance=form.tolerance,
                           halvings=form.halvings)


def train_model(frame, v, seed, where, warm=None):
    """A GP of the variant ``v`` trained on the discrepancies ``frame`` (sized and checked first);
    ``(gp, estimate, health, evaluations)``.

    ``health``: :func:`pipeline.gp.train.fit`'s record under ``v.health`` (a degenerate fit refitted within its
    bounds).  ``warm`` (:class:`pipeline.study.plant_jobs.Warm`) starts the optimiser at another fit's
    hyperparameters instead of ``v.init``, runs at most its number of steps (all of them with ``every_step``)
    and, with a ``gradient_tolerance``, stops when the largest gradient entry falls to it.  ``evaluations``:
    the number of loss evaluations training took.
    """
    from pipeline.gp.export import to_portable
    from pipeline.gp.train import fit   # torch: imported by what trains, not by what only sizes and refuses

    X, y, _, est = planned(v, frame, seed, where, timed=False, level=logging.DEBUG)
    if warm is not None:
        v = warm.settings(v)
    res = fit(with_resolution(v, training_arrays(frame)[0]), X, y, seed=seed, where=where)
    return to_portable(v.name, res.model, res.likelihood, X), est, res.health, res.iterations


def train_job(job):
    """Train one :class:`pipeline.study.plant_jobs.Job` (a task of ``plant_models``' pool).

    Returns the trained GP, its size estimate and, for a plant with ``montecarlo.plant_gp.form: grid``,
    its table and the table's error; for a fold's controller, the AR(1) fit of its residuals on the
    runs it was trained on.  The own plant's tasks tabulate ``models/gp/<variant>`` or fit its residuals.
    """
    import pandas as pd
    import torch
    from linear_operator.utils.errors import NanError, NotPSDError
    from threadpoolctl import threadpool_limits

    from pipeline.gp.evaluate import holdout_one_step
    from pipeline.gp.residuals import ar1, standardised_residuals

    settle()   # the worker's imports out of the collector's view: trim() below scans what this task made
    name, training = job.name, job.training
    threads = torch.get_num_threads()
    # one thread per task wherever it runs (torch and the BLAS numpy calls), as in a loky worker: the same
    # numbers with any montecarlo.workers, whatever this process ran before
    torch.set_num_threads(1)
    blas = threadpool_limits(limits=1, user_api="blas")
    try:
        form = training.form
        if job.task == "own_grid":
            return {"grid": tabulated(load_gp(job.variant), form)}
        if job.task == "own_residuals":
            z = standardised_residuals(pd.read_parquet(config.DISCREPANCY), load_gp(job.variant))
            return {"ar1": ar1(list(z.values()))}
        frame = discrepancies(job.runs, job.source, training, job.all_splits)
        try:
            gp, est, health, evaluations = train_model(frame, job.gp, training.seed, f"plant_models {name}",
                                                       warm=job.warm)
        except (FloatingPointError, NanError, NotPSDError) as exc:
            raise PipelineError(f"plant_models {name}: its {job.variant} GP could not be trained "
                                f"({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
        out = {"gp": gp, "estimate": est, "health": health, "evaluations": evaluations}
        if job.source.startswith("spacing:") and not job.all_splits:   # the GP on top of the spacing model
            out["holdout"] = holdout_one_step(frame, gp)
        if name.endswith("/controller"):
            out["ar1"] = ar1(list(standardised_residuals(frame, gp).values()))
        elif form.form == "grid":
            out["grid"] = tabulated(gp, form)
        return out
    finally:
        blas.restore_original_limits()
        torch.set_num_threads(threads)
        trim()


def sized(jobs, training, workers, memory_gb):
    """Every job's :class:`pipeline.gp.sizing.Estimate` (by name), made and refused before the first is trained,
    from its training rows alone (they do not depend on the model, so no free run is simulated here; each task
    builds its model's table once); the largest on one log line."""
    sizes = {j.name: planned(j.gp, discrepancies(j.runs, None, training, j.all_splits), training.seed,
                             f"plant_models {j.name}", timed=False, level=None)[3] for j in jobs}
    check_parallel(sizes, workers, memory_gb)
    largest = max(sizes, key=lambda k: sizes[k].peak_bytes)
    log.info("plant_models: %d GPs on %d worker(s); the largest, %s: %s", len(sizes), workers, largest,
             sizes[largest].line())
    return sizes


def check_parallel(sizes, workers, memory_gb):
    """Refuse (before training) when the ``workers`` largest models together exceed ``resources.memory_gb``."""
    peaks = sorted((e.peak_bytes for e in sizes.values()), reverse=True)[:max(int(workers), 1)]
    budget = sizing.budget_bytes(memory_gb)
    if sum(peaks) > budget:
        raise PipelineError(f"plant_models: the {len(peaks)} largest GPs trained at once need about "
                            f"{sizing.gib(sum(peaks)):.1f} GiB, the budget is {sizing.gib(budget):.1f} GiB; lower "
                            "montecarlo.workers or gp.exact.max_points, or raise resources.memory_gb")
