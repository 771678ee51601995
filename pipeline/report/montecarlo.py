"""Report section on the Monte-Carlo safety study: plants, controllers, the p_def sweep, speed limits."""

from pipeline.common import config
from pipeline.montecarlo.plants import CAR_FOLLOWING_KINDS
from pipeline.montecarlo.settings import population_drivers
from pipeline.report.format import ci, figure, fmt, table

SCENARIO_HEADER = ["plant", "controller", "collision rate", "P(step) gap >= Delta", "P(run)", "min gap p5 m",
                   "min gap median m", "AV1 distance m", "AVs at v_max", "slack (sum)"]
CALIBRATION_HEADER = ["scenario", "plant", "controller", "beyond i=1", "i=5", "i=10", "coverage i=1", "i=5", "i=10",
                      "rmse i=1", "i=5", "i=10"]
CALIBRATION_STAGES = (0, 4, 9)    # indices of horizon stages 1, 5 and 10 (0.1, 0.5 and 1 s ahead)
SWEEP_HEADER = ["controller", "P(step)", "min gap p5 m", "AV1 distance m", "AVs at v_max", "collision rate"]


def section_montecarlo(mc, sweep, settings, mcp, pooled_folds=None):
    """The whole Monte-Carlo section: set-up, one table per scenario, the chance-constraint verdicts with the
    calibration, and the p_def sweep. Composes the helpers below; all the numbers come from the metrics files,
    the set-up's words from ``settings`` (:class:`pipeline.montecarlo.settings.MonteCarlo`); ``pooled_folds``
    (``plant_models``' metrics) names the leave-one-driver-out folds that face a pooled controller."""
    res = mc.get("results")
    parts = intro(mc, settings)
    if pooled_folds:
        parts[-2] += " " + pooled_folds_text(pooled_folds)
    p_def = mc.get("p_def")
    answers = []
    for scenario in settings.scenarios:
        parts += scenario_table(mc, scenario, settings.plants, settings.controllers)
        answers += scenario_answers(res, scenario, settings.plants, settings.controllers, p_def)
    parts += collisions_section(res, settings, {p: mc.get("correlation", p) for p in settings.plants})
    parts += chance_constraint_section(mc, mcp, answers)
    parts += knowing_the_gap_section(res, settings, p_def, mc.get("calibration")["per"])
    parts += tradeoff_section(sweep, settings.plants)
    return "\n".join(parts)


def intro(mc, settings):
    """The section's heading and opening paragraph: how many rollouts, the plants, and what P(step)/P(run) mean,
    so the reader knows what the tables below measure before reading them."""
    p_def, delta = mc.get("p_def"), mc.get("delta")
    return ["## Safety under uncertain and mismatched drivers (Monte Carlo)", "",
            f"{mc.get('rollouts_total')} seeded rollouts ({settings.rollouts} per scenario x plant x controller, "
            f"{mc.get('workers')} {mc.get('backend')} workers, {fmt(mc.get('rollouts_per_second'), 2)} rollouts/s, "
            f"{fmt(mc.get('wall_seconds'), 0)} s). "
            f"The HV deviates from its model by draws of the plant GP's predictive distribution "
            f"({'latent + noise' if settings.include_noise else 'latent'} variance) each step; plants: "
            + plants_text(mc, settings.plants)
            + ". All controllers face the same draws. " + speed_limit_text(mc.get("hv_speed_limit"), mc.get("v_max"))
            + " Intervals are "
            f"{int(100 * settings.confidence)} %: {mc.get('ci_method')}. Gap statistics leave out the first "
            f"{settings.closed_loop.exclude_start} s. *P(step)*: share of steps with HV-AV gap >= "
            f"Delta = {fmt(delta, 0)} m, to compare with p_def = {p_def}; *P(run)*: rollouts whose gap never drops "
            "below Delta. " + plant_gp_text(mc.get("plant_gp")) + " " + plant_health_text(mc.data.get("plant_health")),
            ""]


def pooled_folds_text(pooled):
    """Which leave-one-driver-out folds face the pooled gap-predicting controller, and why, in one sentence."""
    drivers = pooled.get("lodo_gap", [])
    if not drivers:
        return ""
    names = ", ".join(f"`{d}`" for d in drivers)
    one = len(drivers) == 1
    return (f"{names} {'has' if one else 'have'} no run with positions: no spacing model saw "
            f"{'that driver' if one else 'those drivers'}, so in {'its' if one else 'their'} leave-one-driver-out "
            f"fold{'' if one else 's'} the gap-predicting controller is the pooled one (`own_gap/controller`, "
            "with its residual model and rho; models/plants/summary.json `pooled_folds`).")


def plant_health_text(health):
    """Which plants' human GPs are degenerate fits (``plant_health``, :mod:`pipeline.gp.health`), in one sentence."""
    if health is None:
        return ""
    bad = {p: h["degenerate"] for p, h in health.items() if h["degenerate"]}
    checked = sum(h["checked"] for h in health.values())
    if not bad:
        return f"Every plant's human GP ({checked} fits checked) is a sound fit (`gp.health`)."
    return ("Degenerate plant GP fits (`gp.health`; read these plants' rows as a model's failure, not a driver's): "
            + "; ".join(f"{p}: {len(m)} of its folds ({', '.join(m[:3])}{' ...' if len(m) > 3 else ''})"
                        for p, m in bad.items()) + ".")


GAP_MODELS = ("own_gap", "lodo_gap")


def answers_gap(plant):
    """Whether the human of ``plant`` (a ``montecarlo.plants`` entry) answers the gap: a gap model, or a
    population drawn from the gap-answering drivers (``drivers``, by default ``lodo_gap``)."""
    model = plant["model"]
    return (model in GAP_MODELS or model in CAR_FOLLOWING_KINDS
            or (model == "population" and population_drivers(plant) in GAP_MODELS))


def plants_text(mc, plants):
    """The plants as ``name`` (model, correlation, which human), ``; ``-separated: which driver each plant
    simulates, how persistent its deviation is and whether it answers the gap."""
    text = "; ".join(f"`{name}` ({d['model']}, correlation {fmt(mc.get('correlation', name), 3)}, "
                     f"{'answers the gap' if answers_gap(d) else 'velocity only'})"
                     for name, d in plants.items())
    if any(answers_gap(d) for d in plants.values()):
        text += (". A human who *answers the gap* is the spacing model of the section above (identified from the "
                 "data, with a GP on its own discrepancies); a *velocity-only* human follows eq. (13) and never "
                 "answers the gap: those plants stay as the stress case")
    return text


def scenario_row(plant, controller, m):
    """One row of a scenario table from the rollout summary ``m`` of one plant and controller."""
    return [plant, controller, ci(m["collision_rate"], 1, pct=True), ci(m["p_step_gap_ok"], 3),
            ci(m["p_run_gap_ok"], 2), ci(m["min_gap_p5"]), ci(m["min_gap_median"]),
            ci(m["distance_av1"], 1), at_v_max(m), ci(m["slack_total"], 1)]


def scenario_table(mc, scenario, plants, controllers):
    """A scenario's subsection: the table of every plant x controller, then its minimum-gap and gap-fan figures.
    Reads each summary with ``mc.get`` so that a missing controller is reported by name."""
    rows = [scenario_row(plant, c, mc.get("results", scenario, plant, c)) for plant in plants for c in controllers]
    return [f"### {scenario}", "",
            table(SCENARIO_HEADER, rows), "",
            figure(config.FIGURES / "montecarlo" / f"min_gap_{scenario}.png", f"minimum gap, {scenario}"), "",
            *[figure(config.FIGURES / "montecarlo" / f"gap_fan_{scenario}_{plant}.png", f"gap fan {scenario} {plant}")
              for plant in plants], ""]


def gp_controllers(controllers):
    """The chance-constrained controllers (``gp``, ``gp_ar1``, ...): the ones whose P(step) is judged against p_def."""
    return [c for c in controllers if c.startswith("gp")]


def verdict(q, p_def):
    """Where the interval ``q`` (value/ci_low/ci_high) of P(step) lies relative to p_def: wholly at or above it,
    straddling it, or wholly below it. Pure; the wording of the per-plant answers."""
    if q["ci_low"] >= p_def:
        return "at or above p_def (the whole interval)"
    if q["ci_high"] >= p_def:
        return "consistent with p_def"
    return "below p_def (the interval excludes it)"


def beyond_text(g):
    """`` (k of n with the HV faster than the AVs' speed limit ...)``: how many of summary ``g``'s collisions no AV
    could have avoided; blank without collisions or for results that do not count them."""
    beyond = g.get("collisions_hv_beyond_v_max")
    if not g["collision_rate"]["count"] or beyond is None:
        return ""
    return (f" ({beyond} of {g['collision_rate']['count']} with the HV faster than the AVs' "
            "speed limit, which no AV can keep ahead of)")


def answer_line(scenario, plant, name, g, p_def):
    """The bullet answering, for one scenario, plant and chance-constrained controller ``name`` with summary ``g``,
    whether P(step) meets p_def, and at what collision rate and distance."""
    q = g["p_step_gap_ok"]
    return (f"- {scenario}, plant `{plant}`, `{name}`: P(step) {ci(q, 3)}, {verdict(q, p_def)}; collision rate "
            f"{ci(g['collision_rate'], 1, pct=True)}" + beyond_text(g) + f"; AV1 distance {ci(g['distance_av1'], 1)} m"
            + at_limit_text(g) + ".")


def scenario_answers(res, scenario, plants, controllers, p_def):
    """The answer bullets of one scenario, plant by plant, for each chance-constrained controller."""
    return [answer_line(scenario, plant, name, res[scenario][plant][name], p_def)
            for plant in plants for name in gp_controllers(controllers)]


def calibration_rows(cal):
    """The calibration table's rows: per scenario, plant and chance-constrained controller, the exceedance,
    coverage and RMSE of the predicted HV position at stages 1, 5 and 10."""
    rows = []
    for sc, ps in cal["per"].items():
        for pl, cs in ps.items():
            for name, c in cs.items():
                if not name.startswith("gp"):
                    continue
                rows.append([sc, pl, name] + [f"{c['exceedance'][i]:.3f}" for i in CALIBRATION_STAGES]
                            + [f"{c['coverage'][i]:.3f}" for i in CALIBRATION_STAGES]
                            + [f"{c['rmse'][i]:.2f}" for i in CALIBRATION_STAGES])
    return rows


def chance_constraint_text(p_def):
    """What the chance constraint is and how ``gp``, ``gp_ar1`` and ``gp_ar1_tail`` model the deviation: the
    preamble to the per-plant answers."""
    return (f"The chance constraint (21h) is set per predicted step with p_def = {p_def}. `gp` is eq. (21) as printed "
            "(each step's deviation fresh, the GP's latent variance); `gp_ar1` (`mpc.variants`) models the deviation "
            "as an AR(1) process whose coefficient it estimates from its own training data (for the leave-one-"
            "driver-out folds from the other drivers only), conditions on the deviation it has just measured and "
            "includes the observation noise (`pipeline/mpc/chance.py`); `gp_ar1_tail` is `gp_ar1` whose last "
            "predicted stage also holds the gap the measured deviation is still expected to close after the horizon "
            "(`residual_tail`), so the AVs start earlier to keep ahead of a persistently faster human: the column "
            "*AVs at v_max* counts the rollouts in which the AVs ran up to their speed limit doing so; `gp_ar1_gap` "
            "is `gp_ar1` whose prediction includes the human's identified spacing response (below). Per plant:")


def calibration_text(cal, p_def):
    """The paragraph introducing the calibration table, with the values each column should take for p_def."""
    return ("**Calibration** of the predicted HV position over the horizon: the share of realised positions beyond "
            f"the bound mean + {fmt(cal['band'], 3)} sd the chance constraint allowed for (should be "
            f"{fmt(1 - p_def, 2)}), the coverage of the two-sided band (should be {fmt(2 * p_def - 1, 2)}) and the "
            "RMSE (m), at stages 1, 5 and 10 (0.1, 0.5 and 1 s ahead).")


def chance_constraint_section(mc, mcp, answers):
    """The subsection on whether the chance constraint holds: the controllers, the per-plant ``answers``, the
    HV speed-limit comparison and the calibration table."""
    p_def = mc.get("p_def")
    cal = mc.get("calibration")
    rows = calibration_rows(cal)
    return ["### Does the chance constraint hold for correlated and unseen drivers?", "",
            chance_constraint_text(p_def),
            "", *answers, "",
            *speed_limit_comparison(mcp.get("speed_limit"), mcp.get("rollouts")),
            calibration_text(cal, p_def), "",
            table(CALIBRATION_HEADER, rows), "",
            figure(config.FIGURES / "montecarlo" / "calibration.png", "calibration"), ""]


def sweep_row(label, v):
    """One row of the sweep table from the summary ``v`` of a sweep point or of a reference controller."""
    return [label, ci(v["p_step_gap_ok"], 3), ci(v["min_gap_p5"]), ci(v["distance_av1"], 1), at_v_max(v),
            ci(v["collision_rate"], 1, pct=True)]


def sweep_rows(res):
    """The sweep table's rows under one plant (``res``: its ``curves`` and ``others``): every p_def point of every
    swept controller, then the unswept reference controllers."""
    rows = [sweep_row(f"{name}, p_def {k}", v) for name, pts in res["curves"].items() for k, v in pts.items()]
    return rows + [sweep_row(c, v) for c, v in res["others"].items()]


def sweep_track(name, pts):
    """The bullet saying, for swept controller ``name`` with points ``pts`` (p_def -> summary), at which p_def its
    P(step) meets p_def (``meets_p_def``: ci_high >= that point's p_def), where it falls short and why, and how
    P(step) and the min-gap p5 move from the first point to the last."""
    ok = [k for k, v in pts.items() if v["p_step_gap_ok"]["meets_p_def"]]
    short = [(k, v) for k, v in pts.items() if not v["p_step_gap_ok"]["meets_p_def"]]
    line = f"- `{name}`: P(step) at or above p_def (within its interval) at p_def {', '.join(ok) or 'none'}"
    if short:
        line += "; below at " + "; ".join(f"{k} ({ci(v['p_step_gap_ok'], 3)}{at_limit_text(v)})" for k, v in short)
    ks = list(pts)
    first, last = pts[ks[0]], pts[ks[-1]]
    line += (f"; P(step) {fmt(first['p_step_gap_ok']['value'], 3)} to {fmt(last['p_step_gap_ok']['value'], 3)} "
             f"and min-gap p5 {fmt(first['min_gap_p5']['value'])} to {fmt(last['min_gap_p5']['value'])} m "
             f"from p_def {ks[0]} to {ks[-1]}")
    return line + "."


def sweep_tracks(res):
    """One :func:`sweep_track` bullet per controller swept under one plant: does its delivered P(step) track p_def?"""
    return [sweep_track(name, pts) for name, pts in res["curves"].items()]


def human_of(plants, plant):
    """``answers the gap`` or ``never answers the gap``: the human of ``plant`` (a ``montecarlo.plants`` entry)."""
    return "answers the gap" if answers_gap(plants[plant]) else "never answers the gap"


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


def collisions_above_own(res, settings, correlation, reference="own"):
    """Every scenario, plant and controller whose collision rate exceeds the same controller's under ``reference``
    (the controller's own model as the human), each with what the data says of it.

    ``correlation`` is ``{plant: AR(1) coefficient of its human's deviation}``.  A pair is put down to
    ``prediction`` when the controller predicts a spacing response (``spacing_prediction``) that the plant's
    velocity-only human does not have and the same controller collides no more often than under ``reference``
    under every plant whose human answers the gap; to ``persistence`` when the plant's deviation is more
    correlated than the reference's; otherwise ``unexplained``.  Returns ``[(scenario, plant, controller,
    rate, reference rate, reason)]``.
    """
    if reference not in settings.plants:
        return []
    variants = settings.closed_loop.variants
    predicts_gap = {c for c in settings.controllers if (variants.get(c) or {}).get("spacing_prediction")}
    gap_plants = [p for p, d in settings.plants.items() if answers_gap(d)]
    rows = []
    for sc in settings.scenarios:
        own = res[sc][reference]
        for pl, d in settings.plants.items():
            if pl == reference:
                continue
            for c in settings.controllers:
                rate, ref = res[sc][pl][c]["collision_rate"], own[c]["collision_rate"]
                if rate["value"] <= ref["value"]:
                    continue
                if (c in predicts_gap and not answers_gap(d) and gap_plants
                        and all(res[sc][g][c]["collision_rate"]["value"] <= ref["value"] for g in gap_plants)):
                    reason = "prediction"
                elif correlation.get(pl, 0.0) > correlation.get(reference, 0.0):
                    reason = "persistence"
                else:
                    reason = "unexplained"
                rows.append((sc, pl, c, rate, ref, reason))
    return rows


REASONS = {
    "prediction": "its prediction has the human answer the gap; this human never does (velocity only), and under "
                  "every human who answers the gap the same controller collides no more often than under `own`",
    "persistence": "this human's deviation persists (AR(1) correlation above `own`'s): a human faster than the "
                   "model stays faster for seconds",
    "unexplained": "neither: a controller that is unsafe against this human",
}


def collisions_section(res, settings, correlation, reference="own"):
    """The subsection that lists every plant and controller colliding more often than under ``reference`` and says
    from the data why (:func:`collisions_above_own`): so that no such rate is left for the reader to explain."""
    if reference not in settings.plants:
        return []
    rows = collisions_above_own(res, settings, correlation, reference)
    head = ["### Which plants collide more often than the controller's own human?", ""]
    if not rows:
        return head + [f"**Answer:** none: under every plant each controller collides no more often than under "
                       f"`{reference}`.", ""]
    count = {r: sum(1 for row in rows if row[5] == r) for r in REASONS}
    answer = ("**Answer:** " + f"{len(rows)} scenario x plant x controller cases collide more often than under "
              f"`{reference}`: " + "; ".join(f"{n} by {r} ({REASONS[r]})" for r, n in count.items() if n) + ".")
    table_rows = [[sc, f"`{pl}` ({human_of(settings.plants, pl)}, correlation {fmt(correlation.get(pl), 3)})", f"`{c}`",
                   ci(rate, 1, pct=True), ci(ref, 1, pct=True), reason] for sc, pl, c, rate, ref, reason in rows]
    return head + [answer, "", table(["scenario", "plant", "controller", "collision rate",
                                      f"under `{reference}`", "why"], table_rows), ""]


def sweep_answer(plant, res, plants):
    """One sentence: under ``plant``, does the best swept controller hold P(step) >= p_def at every sweep point?"""
    holds = {name: all(v["p_step_gap_ok"]["meets_p_def"] for v in pts.values()) for name, pts in res["curves"].items()}
    ok = [name for name, h in holds.items() if h]
    human = human_of(plants, plant)
    if ok:
        return (f"**Under `{plant}` (a human who {human}) the chance constraint holds at every p_def swept**: "
                f"{', '.join(f'`{n}`' for n in ok)} deliver{'s' if len(ok) == 1 else ''} P(step) at or above p_def at each point (within the "
                "interval).")
    return (f"**Under `{plant}` (a human who {human}) no swept controller holds P(step) >= p_def at every point**; "
            "the bullets say where each falls short.")


def tradeoff_section(sweep, plants):
    """The subsection on the safety-efficiency trade-off over p_def, one block per sweep run (scenario and plant): the
    one-sentence answer, the sweep table, the tracking bullets and the trade-off figure."""
    parts = ["### Safety-efficiency trade-off over p_def", "",
             f"{sweep.get('rollouts')} rollouts per point (nominal and CSM: the main run's rollouts), under the "
             "velocity-only human (the stress case) and the humans who answer the gap, side by side. Left panel of "
             "each figure: does the delivered P(step) track p_def; right: what it costs in distance.", ""]
    for res in sweep.get("runs"):
        scenario, plant = res["scenario"], res["plant"]
        parts += [f"#### {scenario}, plant `{plant}`", "", sweep_answer(plant, res, plants), "",
                  table(SWEEP_HEADER, sweep_rows(res)), "",
                  "Does P(step) track p_def?", "", *sweep_tracks(res), "",
                  figure(config.FIGURES / "montecarlo_sweep" / f"tradeoff_{scenario}_{plant}.png",
                         f"trade-off, {scenario}, {plant}"), ""]
    return parts


def at_limit_text(m):
    """``; `` and how many rollouts of summary ``m`` had the HV at the AVs' limit, with their share of the short
    steps."""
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
            f"or the exact GP for a margin below 8): largest error at the probe states {g['mean_max_abs']:.1e} m/s "
            f"in the mean and {g['var_max_abs']:.1e} m^2/s^2 in the variance over the plant models.")
