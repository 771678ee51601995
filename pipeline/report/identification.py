"""Report sections on the data and the human model: data quality, eq. (1)/(11) and the ARX, per-driver fits."""

from pipeline.common import config
from pipeline.data.quality import FRAME_GAP_FACTOR, STANDING_SECONDS, STANDING_SPEED
from pipeline.paper import EQ11 as PAPER_TF
from pipeline.paper import RMSE as PAPER_RMSE
from pipeline.report.format import figure, fmt, table


def section_data(dq):
    runs = dq.get("runs")
    rows = []
    for run_id, r in sorted(runs.items()):
        flags = ", ".join(f"{k} {n}" for k, n in sorted(r["flags"].items())) or "none"
        rows.append([run_id, r["driver"], r["scenario"], r["split"], r["samples"], fmt(r["duration_s"], 1), flags])
    s = dq.get("set")
    return "\n".join([
        "## Data and data quality", "",
        f"Dataset `{dq.get('dataset')}`, quality policy `{dq.get('policy')}`, {dq.get('n_flags')} flags "
        "(details in `reports/data_quality.json`). "
        f"Over the {s['runs']} runs: {s['frame_gaps']} frame gaps (clock steps above {FRAME_GAP_FACTOR} x the "
        f"run's median) in {s['runs_with_frame_gaps']} runs, the longest step {fmt(s['step_max'], 3)} s; "
        f"standing periods (follower below {STANDING_SPEED} m/s for {fmt(STANDING_SECONDS, 0)} s or more) in "
        f"{s['runs_standing']} runs, {fmt(s['standing_seconds'], 1)} s in all; the largest follower acceleration "
        f"on the resampled grid {fmt(s['accel_abs_max'], 2)} m/s^2 (raw samples beyond "
        f"`ingest.quality.accel_max` = {fmt(dq.get('thresholds')['accel_max'], 0)} m/s^2 are flagged).", "",
        table(["run", "driver", "scenario", "split", "samples", "duration s", "flags"], rows)])


def on_bound(value, side):
    """A fitted value, marked when the fit stopped on a bound of ``identify.bounds``."""
    return f"{fmt(value, 3)} **[{side} bound]**" if side else fmt(value, 3)


BOUND_NOTE = ("**[upper/lower bound]**: the fit stopped on a bound of `identify.bounds`, so the value is the bound, "
              "not an estimate; widen that bound in `params.yaml` and rerun (docs/identification.md, *Fitting real road data*).")


def section_tf(tf, arx, ident, test_runs):
    fitted, flags = tf.get("fitted"), tf.get("fitted_at_bound")
    rows = [[k, on_bound(fitted[k], flags.get(k)), fmt(PAPER_TF[k], 3),
             fmt(100 * (fitted[k] - PAPER_TF[k]) / PAPER_TF[k], 1) + " %"] for k in PAPER_TF]
    coef = [[name] + [fmt(x, 4) for x in arx.get(src, "c") + arx.get(src, "b")] for name, src in
            (("fitted", "fitted"), ("paper eq. (11)", "paper"))]
    rmse_rows = [[r] + [fmt(ident.get("per_run", r, k), 3) for k in ("rmse_arx_paper", "rmse_arx_fitted", "rmse_csm")]
                 for r in test_runs]
    rmse_rows.append(["**mean (test)**", fmt(ident.get("rmse_arx_paper_test_mean"), 3),
                      fmt(ident.get("rmse_arx_fitted_test_mean"), 3), fmt(ident.get("rmse_csm_test_mean"), 3)])
    figs = "\n".join(figure(config.FIGURES / "arx" / f"{r}.png", f"ARX on {r}") for r in test_runs)
    return "\n".join([
        "## Identified transfer function (eq. 1) against eq. (11)", "",
        f"Output-error fit to the averaged `{tf.get('subset')}` traces ({len(tf.get('traces'))} traces), "
        f"fit RMSE {fmt(tf.get('fit_rmse'), 3)} m/s; the paper's TF on the same traces: "
        f"{fmt(tf.get('paper_rmse_on_same_traces'), 3)} m/s.", "",
        table(["parameter", "fitted", "paper", "difference"], rows), "",
        *([BOUND_NOTE, ""] if flags else []),
        "ARX coefficients (eq. 2-3, Pade(2) + ZOH at T):", "",
        table(["source", "c1", "c2", "c3", "c4", "b1", "b2", "b3", "b4"], coef), "",
        f"Open-loop ARX velocity RMSE on the test runs (m/s); the paper reports {PAPER_RMSE['arx']} for its ARX:", "",
        table(["test run", "ARX (paper TF)", "ARX (fitted TF)", "constant speed model"], rmse_rows), "",
        f"Difference to the paper's {PAPER_RMSE['arx']}: "
        f"{fmt(ident.get('rmse_arx_paper_test_mean') - PAPER_RMSE['arx'], 3)} m/s. "
        f"On G1 the same eq. (11) ARX reproduces {PAPER_RMSE['arx']} to rounding (resampling onto the 0.1 s grid is the only "
        "difference); on another dataset the number is that dataset's, not the paper's. The fitted TF minimises "
        "the error on the averaged train traces; scored run by run on held-out drivers it need not beat eq. (11).",
        "", figs])


def section_drivers(tf, ident):
    names = list(PAPER_TF)
    drivers = ident.get("drivers")
    rows = [[d] + [on_bound(v["tf"][k], tf.get("drivers", d, "at_bound").get(k)) for k in names] +
            [fmt(tf.get("drivers", d, "rmse"), 3),
            fmt(tf.get("drivers", d, "rmse_pooled"), 3), fmt(tf.get("drivers", d, "rmse_paper"), 3)]
            for d, v in sorted(drivers.items())]
    sp = tf.get("driver_spread")
    rows.append(["**mean +/- sd**"] + [f"{fmt(sp[k]['mean'], 3)} +/- {fmt(sp[k]['std'], 3)}" for k in names] + ["", "", ""])
    rows.append(["pooled fit"] + [on_bound(tf.get("fitted", k), tf.get("fitted_at_bound").get(k)) for k in names]
                + ["", "", ""])
    rows.append(["paper eq. (11)"] + [fmt(PAPER_TF[k], 3) for k in names] + ["", "", ""])
    ds = [[name, len(v["runs"])] + [on_bound(v["tf"][k], v["at_bound"].get(k)) for k in names] + [fmt(v["rmse"], 3)]
          for name, v in sorted(tf.get("datasets").items())]
    flagged = any(f["at_bound"] for kind in ("drivers", "datasets") for f in tf.get(kind).values())
    return "\n".join([
        "## Per-driver models", "",
        "Eq. (1) fitted jointly to each driver's runs (all splits; in sample), first start at the pooled fit. "
        "RMSE over all the driver's samples (m/s), own model against the pooled fit and eq. (11). Select one for the "
        "GP and MPC stages with `hv_model.arx_source: driver:NAME` (default `paper`).", "",
        table(["driver"] + names + ["RMSE own", "RMSE pooled", "RMSE eq. (11)"], rows), "",
        "Per dataset (source file):", "",
        table(["dataset", "runs"] + names + ["RMSE"], ds), "",
        *([BOUND_NOTE, ""] if flagged else []),
        figure(config.FIGURES / "arx" / "drivers.png", "parameters per driver")])
