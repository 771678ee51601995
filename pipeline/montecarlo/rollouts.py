"""Monte-Carlo closed loop: seeded rollouts of one controller against a stochastic HV, in lockstep, and their summary.

A batch of rollouts is one :func:`pipeline.mpc.engine.run` with a
:class:`Plant` of ``B`` rollouts that draws each HV's deviation from the plant
GP's predictive distribution (see :mod:`pipeline.mpc.engine`).  A
rollout's random stream depends only on ``(seed, scenario, plant, index)``
(:func:`rollout_rng`), not on the controller, on the batch it is run in or on
which process runs it: every controller faces the same draws (common random
numbers), and a rollout run alone gives the numbers it gives in any batch
(bit for bit; ``tests/test_engine.py``).
"""

import zlib

import numpy as np
from scipy.stats import norm

from pipeline.montecarlo import stats
from pipeline.mpc.engine import run
from pipeline.mpc.loop_metrics import calibration, gaps
from pipeline.mpc.plant import Plant, PlantOptions, initial_positions

#: per-rollout summary columns of :func:`rollouts`
SUMMARY = ("min_gap", "min_gap_av_av", "collision", "frac_steps_gap_ok", "run_gap_ok", "distance_av1", "distance_hv",
           "slack_total", "steps_with_slack", "solver_failures", "ipopt_fallbacks", "qp_iterations_mean", "margin_mean",
           "hv_speed_max", "av_speed_max")


def rollout_rng(seed, scenario, plant, index):
    """The generator of rollout ``index`` of ``plant`` in ``scenario``."""
    key = [int(seed), zlib.crc32(scenario.encode()), zlib.crc32(plant.encode()), int(index)]
    return np.random.default_rng(np.random.SeedSequence(key))


def rollouts(controller, plant_arx, plant_gp, s, segments, duration, spacing, rngs, correlation=0.0,
             include_noise=True, exclude_start=5.0, options=PlantOptions(), calibrate=False, gap_response=None,
             follower=None):
    """Closed loops of ``len(rngs)`` rollouts in lockstep against stochastic HVs; ``(summary, gap_hv_av)``.

    Parameters
    ----------
    controller : QPController or Controller
    plant_arx : ARX
        The plant HV's eq. (3) model.
    plant_gp : PortableGP or GriddedGP
        The plant HV's discrepancy GP (mean and predictive variance).
    s : Settings
        The controller settings (``T``, ``N``, ``n_av``, ``delta``).
    segments : list
        Reference-speed segments of the scenario.
    duration, spacing : float
        Run length (s) and initial spacing (m).
    rngs : list of numpy.random.Generator, or an int
        One generator per rollout; an int ``B`` runs ``B`` deterministic plants (eq. 13).
    correlation : float
        AR(1) coefficient of the standardised draws.
    include_noise : bool
        Draw from the predictive of a measurement (latent + noise variance).
    exclude_start : float
        Seconds at the start left out of the gap statistics (the initial transient).
    options : PlantOptions
        The plant's conventions (eq. 13 by default).
    calibrate : bool
        Also count how the predicted HV positions met the realised ones
        (:func:`pipeline.mpc.loop_metrics.calibration` with ``phi^-1(p_def)``).
    gap_response : optional
        The plant HV's spacing input (``Plant(spacing=...)``): a human who answers the gap.
    follower : optional
        A car-following human in place of eq. (3) (``Plant(follower=...)``, :mod:`pipeline.hv.carfollowing`).

    Returns
    -------
    summary : dict of ndarray (B,)
        ``min_gap`` (HV to last AV after ``exclude_start``), ``min_gap_av_av`` (inf with one AV),
        ``collision`` (any gap <= 0 at any time), ``frac_steps_gap_ok`` (share of steps after
        ``exclude_start`` with gap >= Delta), ``run_gap_ok`` (all of them), ``distance_av1`` /
        ``distance_hv`` (m), ``slack_total``, ``steps_with_slack``, ``solver_failures``,
        ``ipopt_fallbacks``, ``qp_iterations_mean``, ``margin_mean`` (the first stage's HV margin
        (21h) after ``exclude_start``, averaged over the steps), ``hv_speed_max`` (the HV's top speed), ``av_speed_max`` (the
        fastest AV's top speed).
    gap : ndarray (B, steps)
        HV to last AV gap at every step.
    counts : ndarray (3, N), with ``calibrate`` only
        Predictions, inside the ``+- phi^-1(p_def) sd`` band, beyond it ahead, per horizon stage.
    """
    p_av, p_h = initial_positions(s.n_av, spacing)
    stochastic = not isinstance(rngs, (int, np.integer))
    plant = Plant(arx=plant_arx, gp=plant_gp, T=s.T, p_av=p_av, p_h=p_h, batch=None if stochastic else int(rngs),
                  rngs=rngs if stochastic else None, correlation=correlation, include_noise=include_noise,
                  options=options, spacing=gap_response, follower=follower)
    rec = run(controller, plant, segments, duration, s.T, s.N, keep_predictions=calibrate)
    gap, gap_av = gaps(rec)
    late = rec["t"] >= exclude_start

    def per_rollout(x, reduce):
        # a contiguous row per rollout: numpy's reduction order then depends on the row alone, not on the batch
        return reduce(np.ascontiguousarray(x), axis=1)

    ok = gap[:, late] >= s.delta
    summary = {
        "min_gap": gap[:, late].min(axis=1),
        "min_gap_av_av": gap_av[:, late].min(axis=(1, 2)) if s.n_av > 1 else np.full(plant.batch, np.inf),
        "collision": (gap.min(axis=1) <= 0.0) | ((gap_av.min(axis=(1, 2)) <= 0.0) if s.n_av > 1 else False),
        "frac_steps_gap_ok": ok.mean(axis=1), "run_gap_ok": ok.all(axis=1),
        "distance_av1": rec["final"]["p_av"][:, 0] - p_av[0], "distance_hv": rec["final"]["p_h"] - p_h,
        "slack_total": per_rollout(rec["slack_sum"], np.sum), "steps_with_slack": (rec["slack_max"] > 1e-6).sum(axis=1),
        "solver_failures": (~rec["success"].astype(bool)).sum(axis=1), "ipopt_fallbacks": rec["fallback"].sum(axis=1),
        "qp_iterations_mean": rec["iterations"].mean(axis=1), "margin_mean": per_rollout(rec["margin"][:, late], np.mean),
        "hv_speed_max": rec["vh"].max(axis=1), "av_speed_max": rec["v_av"].max(axis=(1, 2)),
    }
    if calibrate:
        return summary, gap, calibration(rec, float(norm.ppf(s.p_def)), int(np.argmax(late)))
    return summary, gap


def summarise(rows, p_def, confidence=0.95, resamples=2000, seed=0, v_max=None):
    """Metrics with confidence intervals over the rollouts of one configuration.

    Parameters
    ----------
    rows : mapping of column -> array, or list of dict
        Per-rollout summaries (the columns of :func:`rollouts`), e.g. a DataFrame.
    p_def : float
        The chance constraint's target probability, compared with the delivered ones.
    v_max : float, optional
        The AVs' speed limit: collisions in which the HV drove faster are counted
        (``collisions_hv_beyond_v_max``; no AV could have kept ahead), and the rollouts whose HV
        reached it (``rollouts_hv_at_v_max``) with their share of all steps below Delta
        (``violation_share_hv_at_v_max``; 0 when no step is below); and the rollouts whose AVs ran up to
        it (``rollouts_av_at_v_max``: the speed a controller may use to keep a faster HV behind).

    Returns
    -------
    dict
        Proportions (``collision_rate``, ``p_run_gap_ok``) with Clopper-Pearson
        intervals and, for ``p_run_gap_ok``, the one-sided binomial p-value of
        "at least p_def"; ``p_step_gap_ok`` (share of steps with gap >= Delta),
        ``min_gap_p5``, ``min_gap_median``, ``distance_av1``, ``distance_hv``,
        ``slack_total`` with percentile-bootstrap intervals over rollouts
        (:mod:`pipeline.montecarlo.stats`).
    """
    if isinstance(rows, list):
        rows = {k: [r[k] for r in rows] for k in rows[0]}
    col = {k: np.asarray(rows[k], dtype=float) for k in rows.keys() if k in SUMMARY}
    n = len(col["min_gap"])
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
    for key in ("distance_av1", "distance_hv", "slack_total", "margin_mean"):
        if key in col:
            out[key] = stats.estimate(col[key], np.mean, **boot)
    out["steps_with_slack_mean"] = float(col["steps_with_slack"].mean())
    out["solver_failures"] = int(col["solver_failures"].sum())
    if "hv_speed_max" in col and v_max is not None:
        hit = col["collision"] > 0
        out["collisions_hv_beyond_v_max"] = int((hit & (col["hv_speed_max"] > v_max)).sum())
        at = col["hv_speed_max"] >= v_max * (1.0 - 1e-12)
        short = 1.0 - col["frac_steps_gap_ok"]
        out["rollouts_hv_at_v_max"] = int(at.sum())
        out["violation_share_hv_at_v_max"] = float(short[at].sum() / short.sum()) if short.sum() > 0 else 0.0
    if "av_speed_max" in col and v_max is not None:
        out["rollouts_av_at_v_max"] = int((col["av_speed_max"] >= v_max * (1.0 - 1e-6)).sum())
    if "ipopt_fallbacks" in col:
        out["ipopt_fallbacks"] = int(col["ipopt_fallbacks"].sum())
        out["qp_iterations_mean"] = float(col["qp_iterations_mean"].mean())
    return out
