"""Stage ``report``: reports/report.md from the metrics and figures, beside the paper's numbers.

Every number comes from a metrics file; a missing file or key stops the stage
with a message naming it (no silent blanks).
"""

import json
import subprocess
from pathlib import Path

from pipeline import config
from pipeline.atomic import file_digest, write_text
from pipeline.errors import PipelineError

PAPER_TF = {"K": 1.0, "Tz": 6.96, "gamma": 0.65, "Tw": 4.76, "Td": 0.512}
PAPER_RMSE = {"arx": 1.88, "arx_gp": 1.21, "improvement_pct": 35.64}
REPORT = Path("reports/report.md")


class Metrics:
    """A metrics file whose missing keys are errors naming the file and the key."""

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.exists():
            raise PipelineError(f"{self.path}: missing; the report needs it (run `dvc repro`)")
        self.data = json.loads(self.path.read_text())

    def get(self, *keys):
        node = self.data
        for i, k in enumerate(keys):
            if not isinstance(node, dict) or k not in node:
                raise PipelineError(f"{self.path}: missing key {'.'.join(map(str, keys[: i + 1]))}; the report needs it")
            node = node[k]
        return node


def revision():
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "unknown", ""
    lock = file_digest("dvc.lock", "md5")[:12] if Path("dvc.lock").exists() else "none"
    return f"git {commit}{' (with uncommitted changes)' if dirty else ''}, dvc.lock md5 {lock}"


def fmt(x, nd=2):
    return "n/a" if x is None else f"{x:.{nd}f}"


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def figure(path, caption):
    rel = Path(path).relative_to("reports") if str(path).startswith("reports") else Path(path)
    if not Path(path).exists():
        raise PipelineError(f"{path}: figure missing; the report needs it")
    return f"![{caption}]({rel.as_posix()})"


def section_data(dq):
    runs = dq.get("runs")
    rows = []
    for run_id, r in sorted(runs.items()):
        flags = ", ".join(f"{k} {n}" for k, n in sorted(r["flags"].items())) or "none"
        rows.append([run_id, r["driver"], r["scenario"], r["split"], r["samples"], fmt(r["duration_s"], 1), flags])
    return "\n".join([
        "## Data and data quality", "",
        f"Dataset `{dq.get('dataset')}`, quality policy `{dq.get('policy')}`, {dq.get('n_flags')} flags "
        "(details in `reports/data_quality.json`).", "",
        table(["run", "driver", "scenario", "split", "samples", "duration s", "flags"], rows)])


def on_bound(value, side):
    """A fitted value, marked when the fit stopped on a bound of ``identify.bounds``."""
    return f"{fmt(value, 3)} **[{side} bound]**" if side else fmt(value, 3)


BOUND_NOTE = ("**[upper/lower bound]**: the fit stopped on a bound of `identify.bounds`, so the value is the bound, "
              "not an estimate; widen that bound in `params.yaml` and rerun (README, *Fitting real road data*).")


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
        "Open-loop ARX velocity RMSE on the test runs (m/s); the paper reports 1.88 for its ARX:", "",
        table(["test run", "ARX (paper TF)", "ARX (fitted TF)", "constant speed model"], rmse_rows), "",
        f"Difference to the paper's 1.88: {fmt(ident.get('rmse_arx_paper_test_mean') - PAPER_RMSE['arx'], 3)} m/s. "
        "On G1 the same eq. (11) ARX reproduces 1.88 to rounding (resampling onto the 0.1 s grid is the only "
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


def training_points(gp, v):
    """``2,160`` or ``5,000 of 98,310 (subset)`` when the variant trained on its ``max_points`` subset."""
    n, available = gp.get(v, "n_train"), gp.get(v, "n_available")
    return f"{n:,} of {available:,} (subset)" if gp.get(v, "subset") else f"{n:,}"


def section_scalable(bench):
    """The exact GP by dense Cholesky and by conjugate gradients on the same rows (``bench_gp``)."""
    paths = bench.get("paths")
    rows = [[path, fmt(v["rmse_arx_gp_mean"], 4), fmt(v["hyperparameters"]["lengthscale"][0], 3),
             fmt(v["hyperparameters"]["noise"], 3), fmt(v["hyperparameters"]["outputscale"], 3),
             fmt(v["train_seconds"], 1), fmt(v["estimate"]["seconds_typical"], 1), fmt(v["peak_rss_mb"], 0),
             fmt(v["estimate"]["peak_bytes"] / 2 ** 20, 0)] for path, v in paths.items()]
    rel = bench.get("cg_vs_cholesky")
    return "\n".join([
        f"The exact GP on its {bench.get('n_train'):,} training rows by dense Cholesky and by gpytorch's conjugate "
        f"gradients + Lanczos (`bench_gp`, each in a fresh process): hold-out RMSE differs by "
        f"{fmt(100 * rel['rmse_relative'], 2)} %, lengthscale by {fmt(100 * rel['hyperparameters_relative']['lengthscale'], 1)} %, "
        f"noise by {fmt(100 * rel['hyperparameters_relative']['noise'], 1)} %.", "",
        table(["path", "ARX+GP RMSE", "lengthscale", "noise", "outputscale", "train s", "estimated s", "peak MB",
               "estimated MB"], rows)])


def section_gp(gp, variants, bench=None):
    rows = []
    subsets = [v for v in variants if gp.get(v, "subset")]
    for v in variants:
        rows.append([v, training_points(gp, v), fmt(gp.get(v, "rmse_arx_mean"), 3), fmt(gp.get(v, "rmse_arx_gp_mean"), 3),
                     fmt(gp.get(v, "improvement_pct"), 1) + " %", fmt(gp.get(v, "coverage_2sigma_mean"), 3),
                     fmt(gp.get(v, "nlpd_mean"), 3), fmt(gp.get(v, "rmse_free_run_mean"), 3),
                     fmt(gp.get(v, "train_seconds"), 1), fmt(gp.get(v, "predict_latency_ms_single_median"), 3)])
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
               "free-run RMSE", "train s", "predict ms"], rows), "",
        *([f"{', '.join(subsets)}: trained on a deterministic subset (the same share of every train run, "
           "`gp.<variant>.max_points`), because all points would not fit this machine's time or memory; the other "
           "variants use every point. Raise `max_points` (the stage prints its estimate first) to use more.", ""]
          if subsets else []),
        "ARX+GP is eq. (9b) with the measured previous state (the paper's protocol). The GP is trained afresh "
        "(our optimiser, initialisation and float64 Cholesky, not the paper's MATLAB fit), so a few hundredths "
        "of a m/s either way are expected. The free-run column feeds the model its own predictions, as the MPC "
        "does over its horizon: most of the one-step gain comes from the measured previous HV velocity, which "
        "a free run does not have.", "", *([section_scalable(bench), ""] if bench is not None else []), *figs])


def section_mpc(mpc, bench):
    rows = []
    for row in mpc.get("table"):
        ours = row["ours"]
        paper = row.get("paper")
        rows.append([row["scenario"], row["controller"], " / ".join(fmt(x) for x in ours),
                     " / ".join(fmt(x) for x in paper) if paper else "n/a",
                     " / ".join(fmt(x) for x in row["difference"]) if row.get("difference") else "n/a"])
    figs = [figure(config.FIGURES / "mpc" / f"{r['scenario']}_{r['controller']}.png", f"{r['scenario']} {r['controller']}")
            for r in mpc.get("table")]
    return "\n".join([
        "## Closed loop against Tables 1-3", "",
        "Each cell: final positions of AV1 / AV2 / HV and the minimum HV-AV gap after 5 s (m).", "",
        table(["scenario", "controller", "ours", "paper", "ours - paper"], rows), "",
        "The plant is ARX + the GP mean learnt here (eq. 13), so absolute positions differ from the paper's, "
        "whose plant carried its own GP; what carries over is the ordering between controllers in each scenario.",
        "", *figs, "", section_bench(bench)])


def section_bench(bench):
    c = bench.get("controllers")
    rows = []
    for name, d in c.items():
        diff = d.get("median_abs_control_difference_to_ipopt")
        rows.append([name, d.get("solver", ""), fmt(d["median_ms"], 3), fmt(d["p95_ms"], 3), fmt(d.get("p99_ms"), 3),
                     fmt(d["max_ms"], 3), "" if diff is None else f"{diff:.1e} / {d['max_abs_control_difference_to_ipopt']:.1e}"])
    dm = bench.get("do_mpc")
    if dm.get("measured"):
        rows.append(["do-mpc (nominal)", "ipopt", fmt(dm["median_ms"], 3), fmt(dm["p95_ms"], 3), fmt(dm["p99_ms"], 3),
                     fmt(dm["max_ms"], 3), f"{dm['median_abs_control_difference_to_nominal']:.1e} (to nominal)"])
    t = bench.get("targets")
    r = bench.get("ratios")
    return "\n".join([
        "## MPC benchmark", "",
        f"Wall time of one controller call, {bench.get('scenario')} scenario, N = {bench.get('N')}. The QP engine's "
        "rows (`qp`) are the calls on the recorded closed-loop states in order, median over "
        f"{bench.get('repeats')} replays; the others are the calls inside their own closed loops. The last column is "
        "the median / largest |first control - IPOPT's| on the same states, IPOPT started from the same plan.", "",
        table(["controller", "solver", "median ms", "p95 ms", "p99 ms", "max ms", "vs IPOPT"], rows), "",
        f"Ratios of medians: published code's formulation / GP-MPC {fmt(r.get('reference_over_gp'), 0)}x, CasADi SQP / "
        f"QP {fmt(r.get('gp_sqp_over_gp'), 1)}x, IPOPT / QP {fmt(r.get('gp_ipopt_over_gp'), 1)}x"
        + (f", do-mpc / nominal QP {fmt(r.get('do_mpc_over_nominal'), 0)}x" if r.get("do_mpc_over_nominal") else
           f"; do-mpc: {dm.get('why', 'not measured')}") + ". "
        f"Targets: GP-MPC median <= {t.get('gp_median_ms')} ms ({'met' if t.get('gp_median_met') else 'missed'}), "
        f"p99 <= {t.get('gp_p99_ms')} ms ({'met' if t.get('gp_p99_met') else 'missed'}); nominal and CSM median <= "
        f"{t.get('nominal_median_ms')} ms ({'met' if t.get('nominal_median_met') and t.get('csm_median_met') else 'missed'}); "
        f"median control difference <= {t.get('control_difference_median')} m/s^2 "
        f"({'met' if t.get('control_difference_met') else 'missed'})."])


def cells(v, nd=2):
    return " / ".join(fmt(x, nd) for x in v) if v else "n/a"


def section_published(replay, prof, mcp):
    """The published closed loop replayed, Tables 1-3 under three profiles, the ladder, the Monte-Carlo questions."""
    parts = ["## The published closed loop and what the paper's tables compared", ""]
    if replay.get("measured"):
        rows = [[name, f"{m['within_tolerance']} / {m['steps']}", f"{m['median_abs_difference']:.1e}",
                 f"{m['max_abs_difference']:.2f}", ", ".join(map(str, m["steps_outside"][:30]))
                 + (" ..." if len(m["steps_outside"]) > 30 else "")]
                for name, m in replay.get("profiles").items()]
        parts += [f"**Replay.** The recorded states of the published nominal braking run (`{replay.get('reference')}`, "
                  "sha256 checked) fed to our nominal controller step by step; its first control against the recorded "
                  f"one (tolerance {next(iter(replay.get('profiles').values()))['tolerance']} m/s^2):", "",
                  table(["profile", "steps within", "median diff m/s^2", "max diff", "steps outside"], rows), "",
                  figure(config.FIGURES / "replay" / "published_nominal.png", "replay"), "",
                  "The published run was produced with the velocity- and acceleration-change terms that eq. (21a) "
                  "does not print: with them the controls agree at almost every step, without them at none.", ""]
    else:
        parts += [f"**Replay** not measured: {replay.get('why')}.", ""]
    names = list(prof.get("order"))
    by = {n: {(r["scenario"], r["controller"]): r for r in prof.get("profiles", n, "table")} for n in names}
    keys = list(by[names[0]])
    rows = [[sc, c] + [cells(by[n][(sc, c)]["ours"]) for n in names] + [cells(by[names[0]][(sc, c)]["paper"])]
            for sc, c in keys]
    parts += ["**Tables 1-3 under three profiles** (final AV1 / AV2 / HV positions and the minimum gap after 5 s, m): "
              "`printed` is eq. (21) as printed for all controllers (the `mpc` stage), `published_code` the published "
              "scripts' protocol (nominal with the change terms and hard constraints, GP-MPC without them and with "
              "the standard-deviation tightening, the published plant and measurement conventions), `like_for_like` "
              "the change terms for every controller, all else as printed.", "",
              table(["scenario", "controller"] + names + ["paper"], rows), "",
              "The paper's rows are G1's; " + ("this run is on G1." if prof.get("dataset") == "g1" else
                                                f"this run is on the `{prof.get('dataset')}` dataset, whose GPs are not "
                                                "the paper's, so the distance to them measures the data as well."), ""]
    answers = []
    for n in names:
        for sc, a in prof.get("profiles", n, "gp_vs_nominal").items():
            answers.append(f"- `{n}`, {sc}: GP-MPC {'travels farther' if a['gp_farther'] else 'does not travel farther'} "
                           f"({fmt(a['distance_gp_minus_nominal'])} m) and {'keeps a larger' if a['gp_larger_gap'] else 'does not keep a larger'} "
                           f"minimum gap ({fmt(a['gap_gp_minus_nominal'])} m) than nominal.")
    parts += ["**Does \"GP-MPC travels farther and keeps a larger gap than nominal\" survive?**", "", *answers, ""]
    lrows = []
    for sc, cs in prof.get("ladder").items():
        for c, d in cs.items():
            for r in d["rungs"]:
                lrows.append([sc, c, r["rung"], cells(r["ours"]), cells(r["step"]), cells(r["to_paper"])])
    parts += ["**Where the remaining difference comes from.** The published profile's groups added one at a time; "
              "*step* is what that group changed, *to paper* what is left (after the last rung: our GP and plant GP "
              "against the authors' MATLAB GP).", "",
              table(["scenario", "controller", "rung", "ours", "step", "to paper"], lrows), ""]
    lf, tg = mcp.get("like_for_like"), mcp.get("tightening")
    mrows = []
    for label, key in (("today (mpc.profile)", "today"), (f"shared cost ({lf['profile']})", "shared_cost")):
        for c in ("nominal", "gp"):
            m = lf[key][c]
            mrows.append([label, c, ci(m["distance_av1"], 1), ci(m["min_gap_p5"]), ci(m["p_step_gap_ok"], 3),
                          ci(m["collision_rate"], 1, pct=True)])
    v0, v1 = lf["gp_vs_nominal_today"], lf["gp_vs_nominal_shared_cost"]
    trows = [[sc, form, ci(d[form]["margin_mean"], 3) if "margin_mean" in d[form] else "n/a",
              ci(d[form]["p_step_gap_ok"], 3), ci(d[form]["min_gap_p5"]), ci(d[form]["distance_av1"], 1)]
             for sc, d in tg["scenarios"].items() for form in ("variance", "std")]
    parts += [f"**The same question in the Monte Carlo** ({lf['scenario']}, plant `{lf['plant']}`, {mcp.get('rollouts')} "
              "rollouts per row):", "",
              table(["cost", "controller", "AV1 distance m", "min gap p5 m", "P(step)", "collision rate"], mrows), "",
              f"GP-MPC minus nominal, today: {fmt(v0['distance_gp_minus_nominal'])} m distance, "
              f"{fmt(v0['min_gap_p5_gp_minus_nominal'])} m min-gap p5; sharing one cost: "
              f"{fmt(v1['distance_gp_minus_nominal'])} m, {fmt(v1['min_gap_p5_gp_minus_nominal'])} m.", "",
              f"**Tightening units** (GP-MPC, plant `{tg['plant']}`, p_def = {tg['p_def']}): the margin (21h) of the "
              "first stage averaged over the run, and what it buys.", "",
              table(["scenario", "tightening", "mean margin m", "P(step)", "min gap p5 m", "AV1 distance m"], trows)]
    return "\n".join(parts)


def section_measurement(prof, mcp):
    """Where the HV prediction (21d) starts: the controllers' own ARX filter or the measured HV velocities."""
    names = prof.get("order")
    parts = ["## What the controller measures: where the HV prediction starts", "",
             "A sensor gives the controller the HV's position and actual (GP-corrected) velocity; the plant's "
             "internal ARX states stay inside the plant. The prediction (21d) starts either from the controller's "
             "own ARX filter of the last AV's velocity (`prediction_start: arx`, which for the controller's own plant "
             "reproduces the plant's states exactly) or from the measured velocities (`measured`, the published code's "
             "convention; the first stage's GP correction is then already in the measurement).", ""]
    if "measured_start" in names:
        by = {n: {(r["scenario"], r["controller"]): r for r in prof.get("profiles", n, "table")} for n in names}
        rows = [[sc, c, cells(by["printed"][(sc, c)]["ours"]), cells(by["measured_start"][(sc, c)]["ours"])]
                for sc, c in by["printed"]]
        parts += ["Tables 1-3 (final AV1 / AV2 / HV positions, minimum gap after 5 s):", "",
                  table(["scenario", "controller", "own ARX filter", "measured start"], rows), ""]
    ps = mcp.get("prediction_start")
    rows = []
    for sc, pls in ps["results"].items():
        for pl, cs in pls.items():
            for c, d in cs.items():
                for label, key in (("own ARX filter", "arx"), ("measured start", "measured")):
                    m = d[key]
                    cal = d.get(f"calibration_{key}")
                    rmse = " / ".join(f"{cal['rmse'][i]:.2f}" for i in (0, 4, 9)) if cal else "n/a"
                    rows.append([sc, pl, c, label, ci(m["p_step_gap_ok"], 3), ci(m["min_gap_p5"]),
                                 ci(m["distance_av1"], 1), ci(m["collision_rate"], 1, pct=True), rmse])
    parts += [f"Monte Carlo ({mcp.get('rollouts')} rollouts per row; the RMSE of the predicted HV position at stages 1 / 5 "
              "/ 10, m):", "",
              table(["scenario", "plant", "controller", "prediction start", "P(step)", "min gap p5 m", "AV1 distance m",
                     "collision rate", "position RMSE"], rows)]
    return "\n".join(parts)


def ci(m, nd=2, pct=False):
    """``value [low, high]`` of a metric with an interval."""
    k = 100.0 if pct else 1.0
    unit = " %" if pct else ""
    return f"{fmt(k * m['value'], nd)} [{fmt(k * m['ci_low'], nd)}, {fmt(k * m['ci_high'], nd)}]{unit}"


def section_montecarlo(mc, sweep, bench, scale, params, mcp):
    p = config.section(params, "montecarlo")
    res = mc.get("results")
    p_def, delta = mc.get("p_def"), mc.get("delta")
    parts = ["## Safety under uncertain and mismatched drivers (Monte Carlo)", "",
             f"{mc.get('rollouts_total')} seeded rollouts ({p['rollouts']} per scenario x plant x controller, "
             f"{mc.get('workers')} {mc.get('backend')} workers, {fmt(mc.get('rollouts_per_second'), 2)} rollouts/s, "
             f"{fmt(mc.get('wall_seconds'), 0)} s). "
             f"The HV deviates from its model by draws of the plant GP's predictive distribution "
             f"({'latent + noise' if p['include_noise'] else 'latent'} variance) each step; plants: "
             + "; ".join(f"`{name}` ({d['model']}, correlation {fmt(mc.get('correlation', name), 3)})"
                         for name, d in p["plants"].items())
             + ". All controllers face the same draws. " + speed_limit_text(mc.get("hv_speed_limit"), mc.get("v_max"))
             + " Intervals are "
             f"{int(100 * p['confidence'])} %: {mc.get('ci_method')}. Gap statistics leave out the first "
             f"{config.section(params, 'mpc', 'exclude_start')} s. *P(step)*: share of steps with HV-AV gap >= "
             f"Delta = {fmt(delta, 0)} m, to compare with p_def = {p_def}; *P(run)*: rollouts whose gap never drops "
             "below Delta. " + plant_gp_text(mc.get("plant_gp")), ""]
    answers = []
    for scenario in p["scenarios"]:
        rows = []
        for plant in p["plants"]:
            for c in p["controllers"]:
                m = mc.get("results", scenario, plant, c)
                rows.append([plant, c, ci(m["collision_rate"], 1, pct=True), ci(m["p_step_gap_ok"], 3),
                             ci(m["p_run_gap_ok"], 2), ci(m["min_gap_p5"]), ci(m["min_gap_median"]),
                             ci(m["distance_av1"], 1), at_v_max(m), ci(m["slack_total"], 1)])
            for gname in [c for c in p["controllers"] if c.startswith("gp")]:
                g = res[scenario][plant][gname]
                q = g["p_step_gap_ok"]
                verdict = ("at or above p_def (the whole interval)" if q["ci_low"] >= p_def else
                           "consistent with p_def" if q["ci_high"] >= p_def else "below p_def (the interval excludes it)")
                beyond = g.get("collisions_hv_beyond_v_max")
                answers.append(f"- {scenario}, plant `{plant}`, `{gname}`: P(step) {ci(q, 3)}, {verdict}; collision rate "
                               f"{ci(g['collision_rate'], 1, pct=True)}"
                               + (f" ({beyond} of {g['collision_rate']['count']} with the HV faster than the AVs' "
                                  "speed limit, which no AV can keep ahead of)" if g["collision_rate"]["count"] and beyond
                                  is not None else "") + f"; AV1 distance {ci(g['distance_av1'], 1)} m"
                               + at_limit_text(g) + ".")
        parts += [f"### {scenario}", "",
                  table(["plant", "controller", "collision rate", "P(step) gap >= Delta", "P(run)", "min gap p5 m",
                         "min gap median m", "AV1 distance m", "AVs at v_max", "slack (sum)"], rows), "",
                  figure(config.FIGURES / "montecarlo" / f"min_gap_{scenario}.png", f"minimum gap, {scenario}"), "",
                  *[figure(config.FIGURES / "montecarlo" / f"gap_fan_{scenario}_{plant}.png", f"gap fan {scenario} {plant}")
                    for plant in p["plants"]], ""]
    cal = mc.get("calibration")
    crows = []
    for sc, ps in cal["per"].items():
        for pl, cs in ps.items():
            for name, c in cs.items():
                if not name.startswith("gp"):
                    continue
                crows.append([sc, pl, name] + [f"{c['exceedance'][i]:.3f}" for i in (0, 4, 9)]
                             + [f"{c['coverage'][i]:.3f}" for i in (0, 4, 9)] + [f"{c['rmse'][i]:.2f}" for i in (0, 4, 9)])
    parts += ["### Does the chance constraint hold for correlated and unseen drivers?", "",
              f"The chance constraint (21h) is set per predicted step with p_def = {p_def}. `gp` is eq. (21) as printed "
              "(each step's deviation fresh, the GP's latent variance); `gp_ar1` (`mpc.variants`) models the deviation "
              "as an AR(1) process whose coefficient it estimates from its own training data (for the leave-one-"
              "driver-out folds from the other drivers only), conditions on the deviation it has just measured and "
              "includes the observation noise (`pipeline/mpc/chance.py`); `gp_ar1_tail` is `gp_ar1` whose last "
              "predicted stage also holds the gap the measured deviation is still expected to close after the horizon "
              "(`residual_tail`), so the AVs start earlier to keep ahead of a persistently faster human: the column "
              "*AVs at v_max* counts the rollouts in which the AVs ran up to their speed limit doing so. Per plant:",
              "", *answers, "",
              *speed_limit_comparison(mcp.get("speed_limit"), mcp.get("rollouts")),
              "**Calibration** of the predicted HV position over the horizon: the share of realised positions beyond "
              f"the bound mean + {fmt(cal['band'], 3)} sd the chance constraint allowed for (should be "
              f"{fmt(1 - p_def, 2)}), the coverage of the two-sided band (should be {fmt(2 * p_def - 1, 2)}) and the "
              "RMSE (m), at stages 1, 5 and 10 (0.1, 0.5 and 1 s ahead).", "",
              table(["scenario", "plant", "controller", "beyond i=1", "i=5", "i=10", "coverage i=1", "i=5", "i=10",
                     "rmse i=1", "i=5", "i=10"], crows), "",
              figure(config.FIGURES / "montecarlo" / "calibration.png", "calibration"), ""]
    srows = []
    for name, pts in sweep.get("curves").items():
        srows += [[f"{name}, p_def {k}", ci(v["p_step_gap_ok"], 3), ci(v["min_gap_p5"]), ci(v["distance_av1"], 1),
                   at_v_max(v), ci(v["collision_rate"], 1, pct=True)] for k, v in pts.items()]
    srows += [[c, ci(v["p_step_gap_ok"], 3), ci(v["min_gap_p5"]), ci(v["distance_av1"], 1), at_v_max(v),
               ci(v["collision_rate"], 1, pct=True)] for c, v in sweep.get("others").items()]
    ws = bench.get("workers")
    tracks = []
    for name, pts in sweep.get("curves").items():
        ok = [k for k, v in pts.items() if v["p_step_gap_ok"]["meets_p_def"]]    # ci_high >= that point's p_def
        short = [(k, v) for k, v in pts.items() if not v["p_step_gap_ok"]["meets_p_def"]]
        line = f"- `{name}`: P(step) at or above p_def (within its interval) at p_def {', '.join(ok) or 'none'}"
        if short:
            line += "; below at " + "; ".join(
                f"{k} ({ci(v['p_step_gap_ok'], 3)}{at_limit_text(v)})" for k, v in short)
        ks = list(pts)
        line += (f"; P(step) {fmt(pts[ks[0]]['p_step_gap_ok']['value'], 3)} to "
                 f"{fmt(pts[ks[-1]]['p_step_gap_ok']['value'], 3)} and min-gap p5 "
                 f"{fmt(pts[ks[0]]['min_gap_p5']['value'])} to {fmt(pts[ks[-1]]['min_gap_p5']['value'])} m "
                 f"from p_def {ks[0]} to {ks[-1]}")
        tracks.append(line + ".")
    parts += ["### Safety-efficiency trade-off over p_def", "",
              f"{sweep.get('scenario')} scenario, plant `{sweep.get('plant')}`, {sweep.get('rollouts')} rollouts per "
              "point (nominal and CSM: the main run's rollouts). Left panel: does the delivered P(step) track p_def; "
              "right: what it costs in distance.", "",
              table(["controller", "P(step)", "min gap p5 m", "AV1 distance m", "AVs at v_max", "collision rate"],
                    srows), "",
              "Does P(step) track p_def?", "", *tracks, "",
              figure(config.FIGURES / "montecarlo_sweep" / "tradeoff.png", "trade-off"), "",
              "### Monte-Carlo throughput", "",
              f"`bench-montecarlo`: {bench.get('rollouts')} rollouts ({bench.get('scenario')}, plant "
              f"`{bench.get('plant')}`, {bench.get('controller')}) x {bench.get('repeats')} repeats on "
              f"{bench.get('cpu_count')} CPUs: " + ", ".join(
                  f"{w} worker(s) {fmt(v['rollouts_per_second_median'], 2)} rollouts/s" for w, v in ws.items())
              + (f"; speed-up {fmt(bench.get('speedup'), 2)}x" if "speedup" in bench.data else "")
              + f"; identical results across worker counts: {bench.get('identical_results')}. One worker per "
              "controller: " + ", ".join(f"{k} {fmt(v['rollouts_per_second_median_1_worker'], 1)} rollouts/s"
                                         for k, v in bench.get("controllers").items()) + ".", "",
              f"`bench-scale`: {scale.get('rollouts')} rollouts of one configuration ({scale.get('scenario')}, plant "
              f"`{scale.get('plant')}`, {scale.get('controller')}) with {scale.get('workers')} workers in "
              f"{fmt(scale.get('wall_seconds'), 0)} s ({fmt(scale.get('rollouts_per_second'), 1)} rollouts/s), rows "
              "streamed to Parquet and the gap percentiles read from memory-mapped traces; peak resident memory "
              f"{fmt(scale.get('peak_rss_main_mb'), 0)} MB in the main process, "
              + ", ".join(f"{fmt(m, 0)}" for m in scale.get("peak_rss_workers_mb")) + " MB in the workers."]
    return "\n".join(parts)


def at_limit_text(m):
    """``; `` and how many rollouts of summary ``m`` had the HV at the AVs' limit, with their share of the short steps."""
    if not m.get("rollouts_hv_at_v_max"):
        return ""
    return (f"; the HV reached the AVs' speed limit in {m['rollouts_hv_at_v_max']} rollouts, which hold "
            f"{fmt(100 * m['violation_share_hv_at_v_max'], 0)} % of the steps below Delta")


def at_v_max(m):
    """``k / n``: the rollouts of summary ``m`` whose AVs ran up to their speed limit (blank for older results)."""
    k = m.get("rollouts_av_at_v_max")
    return "" if k is None else f"{k} / {m['rollouts']}"


def speed_limit_text(limit, v_max):
    if limit is None:
        return "The plant HV has no speed limit (`montecarlo.hv_speed_limit: null`)."
    return (f"The plant HV obeys the road's speed limit of {fmt(limit, 0)} m/s (`montecarlo.hv_speed_limit`; the AVs' "
            f"limit is {fmt(v_max, 0)} m/s): its actual velocity is clamped to [0, {fmt(limit, 0)}] m/s.")


def speed_limit_comparison(sl, rollouts):
    """The table of ``montecarlo_profiles``' ``speed_limit``: the same controllers with another HV speed limit."""
    name = {None: "none"}
    rows = []
    for sc, pls in sl["results"].items():
        for pl, cs in pls.items():
            for c, d in cs.items():
                for key, limit in (("limit", sl["limit"]), ("other", sl["other"])):
                    m = d[key]
                    rows.append([sc, pl, c, name.get(limit, f"{fmt(limit, 0)} m/s"), ci(m["p_step_gap_ok"], 3),
                                 ci(m["collision_rate"], 1, pct=True), str(m.get("collisions_hv_beyond_v_max", "n/a")),
                                 ci(m["min_gap_p5"]), ci(m["distance_av1"], 1)])
    return [f"**What the HV's speed limit changes** ({rollouts} rollouts per row; the same draws): a deviation that "
            "persists for seconds (the correlated plants) lets an unbounded simulated human drive faster than any "
            "driver in the data and than the AVs may; the AVs flee to their limit and the HV still closes in.", "",
            table(["scenario", "plant", "controller", "HV speed limit", "P(step)", "collision rate",
                   "collisions with HV beyond the AVs' limit", "min gap p5 m", "AV1 distance m"], rows), ""]


def plant_gp_text(g):
    if g.get("form") != "grid":
        return "The plant GP is evaluated exactly at every step."
    return (f"The plant GP's mean and variance are tabulated on a {g['spacing']} m/s grid and interpolated "
            "(bicubic; off the grid, `montecarlo.plant_gp.margin` lengthscales beyond the data, the GP's prior, "
            f"or the exact GP for a margin below 8): largest error at the probe states {g['mean_max_abs']:.1e} m/s in the "
            f"mean and {g['var_max_abs']:.1e} m^2/s^2 in the variance over the plant models.")


def main(params):
    dq, tf, arx = Metrics(config.DATA_QUALITY), Metrics(config.TF_JSON), Metrics(config.ARX_JSON)
    ident, gp = Metrics(config.IDENTIFY_METRICS), Metrics(config.GP_METRICS)
    bench_gp = Metrics(config.BENCH_GP_METRICS)
    mpc, bench = Metrics(config.MPC_METRICS), Metrics(config.BENCH_MPC)
    mc, sweep = Metrics(config.MONTECARLO_METRICS), Metrics(config.MONTECARLO_SWEEP_METRICS)
    bench_mc, scale = Metrics(config.BENCH_MONTECARLO), Metrics(config.BENCH_SCALE)
    replay, prof = Metrics(config.REPLAY_METRICS), Metrics(config.MPC_PROFILES_METRICS)
    mcp = Metrics(config.MONTECARLO_PROFILES_METRICS)
    variants = config.section(params, "gp", "variants")
    parts = [
        "# Study report", "",
        f"Built from {revision()} on dataset `{config.section(params, 'data', 'dataset')}`. "
        "Generated by `python -m pipeline report`; do not edit by hand.", "",
        section_data(dq), "", section_tf(tf, arx, ident, ident.get("test_runs")), "", section_drivers(tf, ident), "",
        section_gp(gp, variants, bench_gp), "", section_mpc(mpc, bench), "", section_published(replay, prof, mcp), "",
        section_measurement(prof, mcp), "",
        section_montecarlo(mc, sweep, bench_mc, scale, params, mcp), "",
    ]
    write_text(REPORT, "\n".join(parts))
    return REPORT
