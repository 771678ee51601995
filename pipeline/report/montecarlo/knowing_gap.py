"""The controllers that predict the human's answer to the gap, against those that do not."""

from pipeline.report.format import ci, fmt, table
from pipeline.report.montecarlo.plants import answers_gap, human_of


def knowing_the_gap_section(res, settings, p_def, cal=None, with_gap="gp_ar1_gap", without="gp_ar1"):
    """Does a prediction that includes the spacing response help? ``with_gap`` against ``without`` (the same
    controller with the velocity-only prediction), per scenario and plant, with the RMSE of the HV position each
    predicts at the horizon's end from the calibration counts ``cal`` when kept; empty unless both ran."""
    if with_gap not in settings.controllers or without not in settings.controllers:
        return []
    rows, dists, dps = [], [], []

    def rmse_end(scenario, plant, name):
        c = (cal or {}).get(scenario, {}).get(plant, {}).get(name)
        return fmt(c["rmse"][-1], 2) if c else "n/a"

    for scenario in settings.scenarios:
        for plant in settings.plants:
            a, b = res[scenario][plant][without], res[scenario][plant][with_gap]
            rel = 100.0 * (b["distance_av1"]["value"] / a["distance_av1"]["value"] - 1.0)
            dists.append(abs(rel))
            dps.append(abs(b["p_step_gap_ok"]["value"] - a["p_step_gap_ok"]["value"]))
            rows.append([scenario, f"`{plant}` ({human_of(settings.plants, plant)})", ci(a["p_step_gap_ok"], 3),
                         ci(b["p_step_gap_ok"], 3), ci(a["collision_rate"], 1, pct=True),
                         ci(b["collision_rate"], 1, pct=True), fmt(a["distance_av1"]["value"], 1),
                         fmt(b["distance_av1"]["value"], 1), f"{rel:+.2f} %",
                         rmse_end(scenario, plant, without), rmse_end(scenario, plant, with_gap)])
    answer = knowing_answer(res, settings, p_def, cal, with_gap, without)
    return ["### Does knowing the spacing response help?", "", answer, "",
            f"`{with_gap}` is `{without}` whose prediction (21d) includes the identified spacing response "
            "(the pooled spacing model facing a plant without folds, the other drivers' spacing model facing a "
            "leave-one-driver-out driver; section *Does the human answer to the gap?*). Across every scenario and "
            f"plant its P(step) differs from `{without}`'s by at most {fmt(max(dps), 3)} and its AV1 distance by at most "
            f"{fmt(max(dists), 2)} %.", "",
            table(["scenario", "plant", f"P(step) {without}", f"P(step) {with_gap}", f"collisions {without}",
                   f"collisions {with_gap}", f"AV1 distance m {without}", f"{with_gap}", "difference",
                   f"HV position RMSE at N, m, {without}", f"{with_gap}"], rows), "",
            "(The RMSE of the HV position the controller predicted N steps ahead against the realised one, over "
            "the rollouts' steps: how well each knows the human it faces.)", ""]


def knowing_answer(res, settings, p_def, cal, with_gap, without):
    """The one-sentence answer of :func:`knowing_the_gap_section`: under the plants whose human answers the gap, is the
    gap-predicting controller's prediction closer and does its P(step) still meet p_def; under the velocity-only
    plants, what believing in a gap response costs in P(step)."""
    gap = [(sc, pl) for sc in settings.scenarios for pl in settings.plants
           if answers_gap(settings.plants[pl])]
    vel = [(sc, pl) for sc in settings.scenarios for pl in settings.plants if (sc, pl) not in gap]
    parts = []
    if gap:
        def mean_rmse(name):
            vals = [cal[sc][pl][name]["rmse"][-1] for sc, pl in gap if cal and name in cal.get(sc, {}).get(pl, {})]
            return sum(vals) / len(vals) if vals else None
        ra, rb = mean_rmse(without), mean_rmse(with_gap)
        meets = all(res[sc][pl][with_gap]["p_step_gap_ok"]["meets_p_def"] for sc, pl in gap)
        text = "under the humans who answer the gap "
        if ra is not None and rb is not None:
            text += (f"its prediction of the HV's position N steps ahead is {'closer' if rb < ra else 'no closer'} "
                     f"(RMSE {fmt(rb, 2)} against {fmt(ra, 2)} m, mean over those plants) and ")
        text += (f"its P(step) {'meets' if meets else 'does not always meet'} p_def = {p_def} "
                 f"(lowest {fmt(min(res[sc][pl][with_gap]['p_step_gap_ok']['value'] for sc, pl in gap), 3)}, "
                 f"`{without}`'s {fmt(min(res[sc][pl][without]['p_step_gap_ok']['value'] for sc, pl in gap), 3)})")
        parts.append(text)
    if vel:
        drop = max(res[sc][pl][without]["p_step_gap_ok"]["value"] - res[sc][pl][with_gap]["p_step_gap_ok"]["value"]
                   for sc, pl in vel)
        parts.append("under the velocity-only humans, which it wrongly expects to answer the gap, its P(step) is "
                     f"{'lower' if drop > 0 else 'not lower'} than `{without}`'s by up to {fmt(max(drop, 0.0), 3)}")
    return "**Answer:** " + "; ".join(parts) + "."
