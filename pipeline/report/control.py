"""Report sections on the closed loop: Tables 1-3, the published protocol, what the controller measures."""

from pipeline.common import config
from pipeline.report.format import cells, ci, figure, fmt, table


def section_mpc(mpc):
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
        "", *figs])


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
