"""Monte-Carlo closed loop: seeded rollouts of one controller against a stochastic HV, and their summary.

A rollout is :func:`pipeline.mpc.closed_loop.run` with a :class:`Plant` that
draws the HV's deviation from the plant GP's predictive distribution (see
:mod:`pipeline.mpc.closed_loop`).  Its random stream depends only on
``(seed, scenario, plant, index)`` (:func:`rollout_rng`), not on the controller
or on which process runs it: every controller faces the same draws (common
random numbers) and a rerun gives the same numbers.
"""

import zlib

import numpy as np

from pipeline import stats
from pipeline.mpc.closed_loop import Plant, initial_positions, metrics, run


def rollout_rng(seed, scenario, plant, index):
    """The generator of rollout ``index`` of ``plant`` in ``scenario``."""
    key = [int(seed), zlib.crc32(scenario.encode()), zlib.crc32(plant.encode()), int(index)]
    return np.random.default_rng(np.random.SeedSequence(key))


def rollout(controller, plant_arx, plant_gp, s, segments, duration, spacing, rng, correlation=0.0,
            include_noise=True, exclude_start=5.0):
    """One closed loop against a stochastic HV; ``(summary, gap_hv_av)``.

    Parameters
    ----------
    controller : Controller
    plant_arx : ARX
        The plant HV's eq. (3) model.
    plant_gp : PortableGP
        The plant HV's discrepancy GP (mean and predictive variance).
    s : Settings
        The controller settings (``T``, ``N``, ``n_av``, ``delta``).
    segments : list
        Reference-speed segments of the scenario.
    duration, spacing : float
        Run length (s) and initial spacing (m).
    rng : numpy.random.Generator or None
        ``None`` gives the deterministic plant of eq. (13).
    correlation : float
        AR(1) coefficient of the standardised draws.
    include_noise : bool
        Draw from the predictive of a measurement (latent + noise variance).
    exclude_start : float
        Seconds at the start left out of the gap statistics (the initial transient).

    Returns
    -------
    summary : dict
        ``min_gap`` (HV to last AV after ``exclude_start``), ``min_gap_av_av``,
        ``collision`` (any gap <= 0 at any time), ``frac_steps_gap_ok`` (share of
        steps after ``exclude_start`` with gap >= Delta), ``run_gap_ok`` (all of them),
        ``distance_av1`` / ``distance_hv`` (m), ``slack_total``, ``steps_with_slack``,
        ``solver_failures``, ``seconds``.
    gap : ndarray
        HV to last AV gap at every step.
    """
    p_av, p_h = initial_positions(s.n_av, spacing)
    plant = Plant(arx=plant_arx, gp=plant_gp, T=s.T, p_av=p_av, p_h=p_h, rng=rng, correlation=correlation,
                  include_noise=include_noise)
    rec = run(controller, plant, segments, duration, s.T, s.N)
    m = metrics(rec, exclude_start)
    gap = rec["p_av"][:, -1] - rec["ph"]
    ok = gap[rec["t"] >= exclude_start] >= s.delta
    av_av = m["min_gap_av_av_after_5s"]
    summary = {
        "min_gap": m["min_gap_hv_av_after_5s"], "min_gap_av_av": np.inf if av_av is None else av_av,
        "collision": m["collision"], "frac_steps_gap_ok": float(ok.mean()), "run_gap_ok": bool(ok.all()),
        "distance_av1": float(rec["final"]["p_av"][0] - p_av[0]), "distance_hv": float(rec["final"]["p_h"] - p_h),
        "slack_total": m["slack_total"], "steps_with_slack": m["steps_with_slack"],
        "solver_failures": m["solver_failures"], "seconds": float(rec["solve_s"].sum()),
    }
    return summary, gap


def summarise(rows, p_def, confidence=0.95, resamples=2000, seed=0):
    """Metrics with confidence intervals over the rollouts of one configuration.

    Parameters
    ----------
    rows : list of dict
        :func:`rollout` summaries.
    p_def : float
        The chance constraint's target probability, compared with the delivered ones.

    Returns
    -------
    dict
        Proportions (``collision_rate``, ``p_run_gap_ok``) with Clopper-Pearson
        intervals and, for ``p_run_gap_ok``, the one-sided binomial p-value of
        "at least p_def"; ``p_step_gap_ok`` (share of steps with gap >= Delta),
        ``min_gap_p5``, ``min_gap_median``, ``distance_av1``, ``distance_hv``,
        ``slack_total`` with percentile-bootstrap intervals over rollouts
        (:mod:`pipeline.stats`).
    """
    n = len(rows)
    col = {k: np.array([r[k] for r in rows], dtype=float) for k in rows[0]}
    boot = dict(confidence=confidence, resamples=resamples, seed=seed)
    out = {"rollouts": n, "p_def": p_def, "confidence": confidence}
    for name, key in (("collision_rate", "collision"), ("p_run_gap_ok", "run_gap_ok")):
        k = int(col[key].sum())
        lo, hi = stats.proportion_ci(k, n, confidence)
        out[name] = {"value": k / n, "ci_low": lo, "ci_high": hi, "count": k}
    out["p_run_gap_ok"]["p_value_below_p_def"] = stats.below_test(out["p_run_gap_ok"]["count"], n, p_def)
    out["p_step_gap_ok"] = stats.estimate(col["frac_steps_gap_ok"], np.mean, **boot)
    out["p_step_gap_ok"]["meets_p_def"] = bool(out["p_step_gap_ok"]["ci_high"] >= p_def)
    out["min_gap_p5"] = stats.estimate(col["min_gap"], stats.p5, **boot)
    out["min_gap_median"] = stats.estimate(col["min_gap"], np.median, **boot)
    for key in ("distance_av1", "distance_hv", "slack_total"):
        out[key] = stats.estimate(col[key], np.mean, **boot)
    out["steps_with_slack_mean"] = float(col["steps_with_slack"].mean())
    out["solver_failures"] = int(col["solver_failures"].sum())
    return out
