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


def section_spacing(sp, spm):
    """``sp``: models/spacing.json, ``spm``: reports/metrics/spacing.json (:class:`pipeline.report.format.Metrics`)."""
    head = ["## Does the human answer to the gap?", ""]
    skipped = spm.get("velocity_only")
    note = ([f"Datasets without positions keep the velocity-only model: "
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
        "The closed-loop tables below (Tables 1-3, the published protocol) use the velocity-only human of eq. (13); "
        "the Monte-Carlo tables name each plant's human (velocity only, or answering the gap).",
    ])
