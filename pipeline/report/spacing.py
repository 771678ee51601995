"""Report section: does the human answer to the gap? (stage ``identify_spacing``)."""

from pipeline.common import config
from pipeline.report.format import figure, fmt, table

MODELS = (("eq11", "eq. (11)"), ("fitted_tf", "fitted TF"), ("spacing_pooled", "spacing, pooled"),
          ("spacing_driver", "spacing, driver's train runs"), ("spacing_lodo", "spacing, other drivers"))
GAINS = ("k_g", "g0", "h")
UNITS = {"k_g": "1/s", "g0": "m", "h": "s"}


def _gain(fit, name):
    v = fmt(fit["model"][name], 3)
    if fit.get("at_bound", {}).get(name):
        v += f" **[{fit['at_bound'][name]} bound]**"
    iv = fit.get("interval")
    return f"{v} [{fmt(iv[name][0], 3)}, {fmt(iv[name][1], 3)}]" if iv else v


def answer(m):
    """The one-sentence answer from the pooled gain's interval."""
    k = m.get("pooled", "model", "k_g")
    lo, hi = m.get("pooled", "interval", "k_g")
    level = m.get("pooled", "resamples")
    if lo > 0:
        return (f"**Yes.** The pooled spacing gain is k_g = {fmt(k, 3)} 1/s, its bootstrap interval "
                f"[{fmt(lo, 3)}, {fmt(hi, 3)}] ({level} resamples of the runs) lies above 0: the drivers brake "
                "as the gap closes and speed up as it opens.")
    return (f"**Not shown by this data.** The pooled spacing gain is k_g = {fmt(k, 3)} 1/s and its bootstrap "
            f"interval [{fmt(lo, 3)}, {fmt(hi, 3)}] ({level} resamples of the runs) includes 0.")


def horizon_text(sp, dt, N, pade_order=2):
    """How much of the pooled model's gap response a prediction of ``N`` steps sees (:meth:`DiscreteHuman.error_step`)."""
    from pipeline.hv.spacing import HumanModel

    model = HumanModel.from_dict(sp.get("pooled")["model"], sp.get("form")).discretise(dt, pade_order)
    three = int(round(3.0 / dt))
    r = 10.0 * model.error_step(max(N, three) + 1)
    return (f"Within the MPC's horizon (N T = {fmt(N * dt, 1)} s) the pooled model's answer to a spacing error of 10 m "
            f"held from the start is {fmt(r[N], 3)} m/s of HV velocity ({fmt(r[three], 2)} m/s after 3 s): the "
            "reaction delay and the lag leave one horizon little of a *new* error's answer to see (centimetres at most "
            "of position). What a controller that knows the response (`gp_ar1_gap` in the Monte-Carlo tables) gains "
            "comes from where its prediction starts, its own filter of the human carrying the answer to the gaps "
            "already driven, and from its GP, which learns the spacing model's smaller discrepancies (the table above).")


def gp_on_top(plants, gp):
    """The GP on top of the pooled spacing model against the one on eq. (11), one step ahead on the test runs.

    ``plants``: reports/metrics/plant_models.json (``spacing_one_step``, written when a gap plant is trained);
    ``gp``: reports/metrics/gp.json (:class:`Metrics`).  Empty when no gap plant was trained."""
    one = plants.data.get("spacing_one_step") or {} if plants is not None else {}
    rows = []
    for name, r in one.items():
        if not r.get("mean"):      # no test run with positions
            continue
        v, m = r["gp"], r["mean"]
        rows.append([f"`{name}` ({v})", fmt(m["rmse_model"], 3), fmt(m["rmse_model_gp"], 3), fmt(m["coverage_2sigma"], 3),
                     fmt(gp.get(v, "rmse_arx_mean"), 3), fmt(gp.get(v, "rmse_arx_gp_mean"), 3),
                     fmt(gp.get(v, "coverage_2sigma_mean"), 3)])
    if not rows:
        return []
    return ["The GP on top of each model (eq. 10 with the model's free run as the nominal velocity; the spacing "
            "model's GPs are the Monte-Carlo gap plant's and the gap-predicting controller's, trained by "
            "`plant_models` on the train runs), one-step hold-out RMSE (m/s) and 2-sigma coverage on the test runs "
            "(eq. 9b, the protocol of the ARX+GP table below):", "",
            table(["GP", "spacing model alone (free run)", "spacing model + GP", "coverage",
                   "eq. (11) alone (free run)", "eq. (11) + GP", "coverage"], rows), ""]


def section_spacing(sp, spm, dt=None, N=None, pade_order=2, plants=None, gp=None):
    """``sp``: models/spacing.json, ``spm``: reports/metrics/spacing.json (:class:`pipeline.report.format.Metrics`);
    ``dt`` and ``N`` (sample time and MPC horizon) add :func:`horizon_text`; ``plants`` (reports/metrics/plant_models.json)
    and ``gp`` (reports/metrics/gp.json) add :func:`gp_on_top`."""
    head = ["## Does the human answer to the gap?", ""]
    skipped = spm.get("velocity_only")
    note = (["Datasets without positions keep the velocity-only model: "
             + "; ".join(f"`{k}` ({v})" for k, v in sorted(skipped.items())) + ".", ""] if skipped else [])
    if not spm.get("fitted"):
        return "\n".join(head + ["No run has positions, so no spacing response was identified.", ""] + note)
    fixed = ", ".join(f"{k} = {v}" for k, v in sp.get("fixed").items()) or "none"
    pooled = sp.get("pooled")
    gain_rows = [["pooled", len(pooled["runs"]), pooled.get("distinct_resamples", "")] +
                 [_gain(pooled, n) for n in GAINS]]
    for d, f in sorted(sp.get("drivers").items()):
        gain_rows.append([d, len(f["runs"]), f.get("distinct_resamples", "n/a")] + [_gain(f, n) for n in GAINS])
    scores = sp.get("scores")
    test = sorted(r for r, v in scores.items() if v["split"] == "test")
    present = [(k, label) for k, label in MODELS if any(k in scores[r] for r in test)]
    run_rows = [[r, scores[r]["driver"]] + [
        f"{fmt(scores[r][k]['velocity_rmse'], 2)} / {fmt(scores[r][k]['gap_rmse'], 1)}" if k in scores[r] else "n/a"
        for k, _ in present] for r in test]
    for split, label in (("test", "**mean (test)**"), ("train", "mean (train)")):
        s = spm.get(split)
        run_rows.append([label, ""] + [
            f"{fmt(s[k]['velocity_rmse'], 2)} / {fmt(s[k]['gap_rmse'], 1)}" + (" (in sample)" if s[k]["seen"] else "")
            if k in s else "n/a" for k, _ in present])
    return "\n".join(head + [
        answer(spm), "",
        f"Model (`identify_spacing.form: {sp.get('form')}`): {sp.get('equation')}. Fitted by output error in free "
        "run, the HV integrating its own position so that the gap it answers to is the simulated one; objective: "
        f"velocity residual plus {sp.get('gap_weight')} x gap residual; held fixed: {fixed}. Intervals: "
        f"{int(round(100 * spm.get('pooled', 'interval_level')))} % percentile bootstrap over runs (a driver with three "
        "runs has at most ten distinct resamples, so its interval is coarse). Per driver: all the driver's runs.", "",
        table(["fit", "runs", "distinct resamples"] + [f"{n} ({UNITS[n]})" for n in GAINS], gain_rows), "",
        "Free-run velocity RMSE (m/s) / gap RMSE (m) on each test run, models that did not see the run "
        "(the means of the train runs below: in sample where marked):", "",
        table(["run", "driver"] + [label for _, label in present], run_rows), "",
        *note,
        figure(config.SPACING_FIGURE, f"free-run gap on {spm.get('figure_run')}"), "",
        *gp_on_top(plants, gp),
        *([horizon_text(sp, dt, N, pade_order), ""] if dt is not None else []),
        "The closed-loop tables below (Tables 1-3, the published protocol) use the velocity-only human of eq. (13); "
        "the Monte-Carlo tables name each plant's human (velocity only, or answering the gap).",
    ])
