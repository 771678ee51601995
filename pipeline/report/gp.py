"""Report section on the GP discrepancy models (eq. 9-10): hold-out accuracy per variant."""

from pipeline.common import config
from pipeline.gp.health import verdict
from pipeline.paper import RMSE as PAPER_RMSE
from pipeline.report.format import figure, fmt, table


def training_points(gp, v):
    """``2,160`` or ``5,000 of 98,310 (subset)`` when the variant trained on its ``max_points`` subset."""
    n, available = gp.get(v, "n_train"), gp.get(v, "n_available")
    return f"{n:,} of {available:,} (subset)" if gp.get(v, "subset") else f"{n:,}"


def choice_text(choice):
    """The sentence on ``auto``: which variant predicts drivers it was not conditioned on best (gp_choice.json)."""
    excluded = choice.get("excluded")
    return (f"*Other drivers*: the one-step RMSE of the discrepancy on folds of whole training drivers, each "
            f"predicted by the variant conditioned on the other drivers ({choice.get('scores', choice.get('variant'), 'folds')} "
            f"folds; pipeline/gp/grouped.py). `auto` (in `mpc.controller_gp`, `mpc.plant_gp`, "
            f"`montecarlo.mismatch_gp`) picks **{choice.get('variant')}**, the lowest among the sound fits"
            + (f" ({', '.join(excluded)} left out as degenerate)" if excluded else "") + ".")


def section_gp(gp, variants, choice):
    rows = []
    subsets = [v for v in variants if gp.get(v, "subset")]
    for v in variants:
        rows.append([v, training_points(gp, v), fmt(gp.get(v, "rmse_arx_mean"), 3), fmt(gp.get(v, "rmse_arx_gp_mean"), 3),
                     fmt(gp.get(v, "improvement_pct"), 1) + " %", fmt(gp.get(v, "coverage_2sigma_mean"), 3),
                     fmt(gp.get(v, "nlpd_mean"), 3), fmt(gp.get(v, "rmse_free_run_mean"), 3),
                     fmt(gp.get(v, "train_seconds"), 1), fmt(gp.get(v, "predict_latency_ms_single_median"), 3),
                     verdict(gp.get(v, "health")), fmt(gp.get(v, "grouped", "rmse"), 3)])
    figs = []
    for v in variants:
        for run_id in sorted(gp.get(v, "per_run")):
            figs.append(figure(config.FIGURES / "gp" / v / f"{run_id}.png", f"{v} on {run_id}"))
    best = min(variants, key=lambda v: gp.get(v, "rmse_arx_gp_mean"))
    diff = gp.get(best, "rmse_arx_gp_mean") - PAPER_RMSE["arx_gp"]
    return "\n".join([
        "## ARX+GP hold-out accuracy (Sec. 2.4) and the GP variants", "",
        f"Paper: ARX {PAPER_RMSE['arx']} -> ARX+GP {PAPER_RMSE['arx_gp']} m/s ({PAPER_RMSE['improvement_pct']} %). "
        f"Best here: `{best}`, {fmt(gp.get(best, 'rmse_arx_gp_mean'), 3)} m/s ({fmt(diff, 3)} m/s from the paper's).", "",
        table(["variant", "training points", "ARX", "ARX+GP", "improvement", "coverage +/-2 sigma", "NLPD",
               "free-run RMSE", "train s", "predict ms", "fit", "other drivers"], rows), "",
        choice_text(choice), "",
        "The fit column checks each trained GP for a degenerate optimum (`gp.health`, pipeline/gp/health.py): an "
        "outputscale beyond "
        f"{fmt(gp.get(variants[0], 'health', 'final', 'max_outputscale_ratio'), 0)} x the target's variance, a "
        "lengthscale below the inputs' resolution (the median step between consecutive training inputs), a noise "
        f"below {fmt(100 * gp.get(variants[0], 'health', 'final', 'min_noise_ratio'), 0)} % of the target's variance, "
        "or a hold-out RMSE above the ARX's. A flagged fit is trained again with "
        "its hyperparameters held to those bounds (\"refitted\"); one still flagged says \"degenerate\".", "",
        *([f"{', '.join(subsets)}: trained on a deterministic subset (the same share of every train run, "
           "`gp.<variant>.max_points`), because all points would not fit this machine's time or memory; the other "
           "variants use every point. Raise `max_points` (the stage prints its estimate first) to use more.", ""]
          if subsets else []),
        "ARX+GP is eq. (9b) with the measured previous state (the paper's protocol). The GP is trained afresh "
        "(our optimiser, initialisation and float64 Cholesky, not the paper's MATLAB fit), so a few hundredths "
        "of a m/s either way are expected. The free-run column feeds the model its own predictions, as the MPC "
        "does over its horizon: most of the one-step gain comes from the measured previous HV velocity, which "
        "a free run does not have.", "", *figs])
