"""Report section: the human models on car-following pairs, beside published calibrations (stage ``car_following``)."""

from pipeline.report.format import ci, figure, fmt, table

LABELS = {
    "spacing_model": ("spacing model, anchored standstill gap (toolkit)", "spacing, mean of pairs"),
    "spacing_model_unanchored": ("spacing model, issue 22's form (toolkit)", "spacing, mean of pairs"),
    "eq1_velocity_only": ("eq. (1), velocity only (toolkit)", "spacing, mean of pairs"),
    "eq11": ("eq. (11) as printed", "not calibrated"),
    "spacing_model_gp": ("spacing model + its GP's mean (toolkit)", "spacing, mean of pairs; GP on its discrepancy"),
}
MODEL_NAMES = {"idm": "IDM", "gipps": "Gipps", "ovm": "OVM"}
PUBLISHED_OBJECTIVES = {"phase": "segment-based", "sample_spacing": "spacing, pooled samples",
                        "sample_speed": "speed, pooled samples"}


def _label(name, cal):
    if name in LABELS:
        return LABELS[name]
    model, objective = name.split("_", 1)
    return (f"{MODEL_NAMES.get(model, model)} (toolkit)", f"{objective}, {cal[name]['aggregate']} samples"
            if cal[name]["aggregate"] == "pooled" else f"{objective}, mean of pairs")


def section_car_following(m, dataset, figure_path, mc=None, settings=None):
    """The comparison table, the protocol check, the figure of one test pair (``m``: car_following.json) and, when
    the Monte Carlo ran plants of these drivers (``mc``: montecarlo.json, ``settings``: its MonteCarlo), their
    safety table (:func:`safety`)."""
    title = "## Real drivers on a highway (NGSIM I-80)" if dataset == "ngsim" else \
        "## Car-following models on this dataset's runs"
    if not m.get("fitted"):
        return "\n".join([title, "", "Not measured: the dataset needs train and test runs with positions "
                          "(without positions: " + ("; ".join(f"{k}, {v}" for k, v in m.get("without_positions").items())
                                                    or "none") + ")."])
    check = m.get("protocol_check")
    out = [title, "",
           f"Every model is calibrated pooled on the {m.get('train_pairs')} train runs by seeded differential "
           f"evolution and then free-run on the {m.get('test_pairs')} test runs, each behind its recorded leader "
           "from its recorded position and speed, at the data's sample time (stage `car_following`, docs/ngsim.md). "
           "Spacing is the net gap to the leader's rear; a pair is collision-free when its simulated gap stays "
           "above zero.", ""]
    if check:
        idm = check.get("idm_sample_spacing")
        if idm:
            verdict = "within" if idm["within"] else "**outside**"
            out += [f"**Protocol check.** The toolkit's IDM on the published IDM parameters (sample spacing "
                    f"calibration) gives {fmt(idm['toolkit'], 4)} m mean spacing RMSE on these test pairs, against the "
                    f"published {fmt(idm['published'], 4)} m ({fmt(100 * idm['relative'], 3)} %, {verdict} "
                    f"{fmt(100 * m.get('protocol_tolerance'), 0)} %)."
                    + ("" if idm["within"] else " The protocols differ: the comparison below is not like for like."),
                    ""]
        rows = [[k, fmt(v["toolkit"], 4), fmt(v["published"], 4), f"{fmt(100 * v['relative'], 3)} %"]
                for k, v in sorted(check.items())]
        out += ["The published parameters of every model, simulated by the toolkit:", "",
                table(["published calibration", "toolkit (m)", "published (m)", "difference"], rows), ""]
    cal = m.get("calibration")
    rows = []
    for name, s in sorted(m.get("test").items(), key=lambda kv: kv[1]["spacing_rmse_mean"]):
        label, objective = _label(name, cal) if name in cal or name in LABELS else (name, "")
        rows.append([label, objective, fmt(s["spacing_rmse_mean"], 2), fmt(s["spacing_rmse_median"], 2),
                     fmt(s["speed_rmse_mean"], 2), f"{fmt(100 * s['collision_free'], 0)} %"])
    for name, s in sorted(m.get("published").items(), key=lambda kv: kv[1]["spacing_rmse_mean"]):
        model, objective = name.split("_", 1)
        cf = "n/a" if s["collision_free"] is None else f"{fmt(100 * s['collision_free'], 0)} %"
        rows.append([f"{MODEL_NAMES.get(model, model)} (published)", PUBLISHED_OBJECTIVES.get(objective, objective),
                     fmt(s["spacing_rmse_mean"], 2), fmt(s["spacing_rmse_median"], 2), fmt(s["speed_rmse_mean"], 2),
                     cf])
    out += [f"Test runs ({m.get('test_pairs')}), free run:", "",
            table(["model", "calibration objective", "spacing RMSE mean (m)", "median (m)", "speed RMSE mean (m/s)",
                   "collision-free"], rows), ""]
    g = m.get("gp")
    out += [f"**The GP on top of the spacing model** ({g['variant']}, trained on {g['train_rows']} discrepancy rows of "
            "the train runs, eq. (10) with the model's free run). One step ahead on the test runs (eq. 9b, the "
            f"measured state): velocity RMSE {fmt(g['one_step']['rmse_model_mean'], 3)} m/s for the model alone, "
            f"{fmt(g['one_step']['rmse_model_gp_mean'], 3)} m/s with the GP, +/-2 sigma coverage "
            f"{fmt(100 * g['one_step']['coverage_2sigma'], 1)} %.", "",
            f"**Free-run band of the gap.** {g['samples']} seeded runs of the GP-corrected model per test run, as the "
            "Monte-Carlo plants simulate their human (the GP's draws AR(1)-correlated with "
            f"rho = {fmt(g['rho'], 4)}, the model answering the gap they open), from the run's recorded state:", "",
            table(["runs drawn from", f"{fmt(100 * g['level'], 0)} % band covers (recorded gap samples)",
                   "median over test runs", "mean width (m)"],
                  [[f"the {g['drivers_in_population']} train drivers whose own spacing response (k_g, g0, h) stopped "
                    "on no bound, one drawn per run; a GP on what the drivers' own models leave "
                    f"(rho = {fmt(g['population_gp']['rho'], 4)})", f"{fmt(100 * g['band']['coverage'], 1)} %",
                    f"{fmt(100 * g['band']['coverage_per_pair_median'], 1)} %", fmt(g['band']['width_mean'], 1)],
                   ["the pooled spacing model and its GP", f"{fmt(100 * g['band_pooled']['coverage'], 1)} %",
                    f"{fmt(100 * g['band_pooled']['coverage_per_pair_median'], 1)} %",
                    fmt(g['band_pooled']['width_mean'], 1)]]), "",
            ("The pooled model's GP learns how far a driver's velocity strays from the model, not that drivers keep "
             "different gaps: the model answers every deviation the draws open, and its band covers less than the "
             "level for an unseen driver. Drawing each run's spacing response from the train drivers' own fits "
             "carries that difference into the band."
             if g["band_pooled"]["coverage"] < g["level"] - 0.05 < g["band"]["coverage"] else
             "Both bands are within 5 points of their level." if min(g["band_pooled"]["coverage"], g["band"]["coverage"])
             >= g["level"] - 0.05 else "The population's band too covers less than its level by more than 5 points."),
            ""]
    d = m.get("drivers")
    out += [f"**The train drivers' own spacing responses** ({d['drivers']} drivers, each fitted on its own run with "
            f"the pooled dynamics held; {d['at_bound']} stopped on a bound), 5th / 50th / 95th percentiles: "
            + ", ".join(f"{n} {fmt(d[n]['p5'], 2)} / {fmt(d[n]['p50'], 2)} / {fmt(d[n]['p95'], 2)} {u}"
                        for n, u in (("k_g", "1/s"), ("g0", "m"), ("h", "s"))) + ". "
            f"Each fit's {fmt(100 * m.get('driver_interval_level'), 0)} % interval counts its gap residuals' "
            "AR(1) correlation. A free run's gap error is close to a unit root (lag-1 correlation near one), so the "
            "count of independent samples falls below one (median "
            f"{fmt(d['effective_samples_median'], 1)}) and {d['unpinned']} runs pin nothing: their interval is the "
            "bounds. Read these intervals as a diagnostic (one run does not pin a driver's k_g, g0, h), not as "
            "calibrated ones: the stationary AR(1) they assume does not hold that close to a unit root. "
            "Median interval widths: "
            + ", ".join(f"{n} {fmt(d[n]['interval_width_median'], 2)} {u}"
                        for n, u in (("k_g", "1/s"), ("g0", "m"), ("h", "s"))) + ".", ""]
    best = m.get("test", "spacing_model")
    out += [f"The toolkit's spacing model: {fmt(best['spacing_rmse_mean'], 2)} m mean spacing RMSE, speed "
            f"{fmt(best['speed_rmse_mean'], 3)} m/s, {fmt(100 * best['collision_free'], 0)} % of the pairs "
            "collision-free.", "",
            figure(figure_path, f"{m.get('figure_pair')}: recorded and simulated gap"), ""]
    if mc is not None and settings is not None:
        out += safety(m, mc, settings)
    return "\n".join(out)


PLANT_WORDS = {"population": "each rollout one of the {n} population drivers (fits on no bound), drawn at random",
               "tail": "each rollout one of the {n} tail drivers (desired gap g0 + h v at {speed} m/s at or below "
                       "{cut} m, the population's {q} % quantile)"}


def safety(m, mc, settings):
    """The Monte Carlo against these drivers: every controller against each plant of the ``car_following`` export,
    the paired comparison of the gap-predicting controller with the one that does not predict the gap, and where
    the drivers' models are extrapolated."""
    from pipeline.montecarlo.plants import CAR_FOLLOWING_KINDS

    plants = {k: v for k, v in settings.plants.items() if v.model in CAR_FOLLOWING_KINDS}
    if not plants:
        return []
    p = m.get("plants")
    speeds = m.get("train_speed")
    refs = [v for sc in settings.scenarios for _, v in settings.closed_loop.segments(sc)]
    words = []
    for name, d in plants.items():
        if d.model == "car_following_idm":
            words.append(f"`{name}`: the toolkit's IDM calibrated on the train pairs (spacing objective), a "
                         "deterministic human: its rollouts are one closed loop repeated, so its rows give that "
                         "loop's figures without intervals")
        else:
            fam = d.car_following_drivers
            words.append(f"`{name}`: " + PLANT_WORDS[fam].format(
                n=p[fam], speed=fmt(p["tail_thresholds"]["speed"], 0), cut=fmt(p["tail_thresholds"]["desired_gap"], 1),
                q=fmt(100 * p["tail_thresholds"]["quantile"], 0)) + ", its spacing model from its own run and the "
                "population's GP on top, AR(1)-correlated")
    out = ["### Safety against these drivers (Monte Carlo)", "",
           "The controllers predict the human with the models identified on the same train pairs from their recorded "
           "runs: eq. (1) velocity only with a GP on its discrepancies, and, for the controller that predicts the "
           "human's answer to the gap (`gp_ar1_gap`), the pooled spacing model with its GP. The plants are the same "
           "train drivers, so the controllers' models meet drivers they were pooled over (an in-sample test of "
           "them; each plant driver's own spacing response is its own fit, not the pooled one). Plants: "
           + "; ".join(words) + ". "
           f"The train runs' speeds span {fmt(speeds['p5'], 1)}-{fmt(speeds['p95'], 1)} m/s (5th-95th percentile, "
           f"at most {fmt(speeds['max'], 1)} m/s); the platoon's scenarios drive at {fmt(min(refs), 0)}-"
           f"{fmt(max(refs), 0)} m/s: above "
           f"{fmt(speeds['max'], 1)} m/s every one of these models is extrapolated, the desired gaps g0 + h v "
           "furthest of all.", ""]
    rows = []
    for scenario in settings.scenarios:
        for plant, entry in plants.items():
            for c in settings.controllers:
                r = mc.get("results", scenario, plant, c)
                once = entry.model == "car_following_idm"   # one deterministic loop, repeated
                rows.append([scenario, plant, c,
                             f"{fmt(100 * r['collision_rate']['value'], 1)} %" if once
                             else ci(r["collision_rate"], 1, pct=True),
                             fmt(r["p_step_gap_ok"]["value"], 3) if once else ci(r["p_step_gap_ok"], 3),
                             fmt(r["min_gap_p5"]["value"]) if once else ci(r["min_gap_p5"]),
                             str(r.get("rollouts_hv_at_v_max", "n/a")), str(r.get("rollouts_av_at_v_max", "n/a"))])
    out += [table(["scenario", "plant", "controller", "collisions", "P(step)", "min gap p5 (m)",
                   "rollouts with the HV at v_max", "with the AVs at v_max"], rows), ""]
    pairs = mc.data.get("gap_prediction", {})
    lines = []
    for scenario in settings.scenarios:
        for plant in plants:
            cmp = pairs.get(scenario, {}).get(plant)
            if cmp is None:
                continue
            d = cmp["difference"]
            verdict = "less safe" if cmp["less_safe"] else "not less safe"
            lines.append([scenario, plant, ci(d, 4), f"{cmp['collisions'][cmp['treated']]} / "
                          f"{cmp['collisions'][cmp['baseline']]}", verdict])
    if lines:
        out += ["**Predicting the human's answer to the gap, against drivers who answer differently.** "
                "`gp_ar1_gap` minus `gp_ar1`, rollout by rollout (the same driver and draws): the difference of "
                "their shares of steps with gap >= Delta, with a bootstrap interval over the rollouts, so "
                "conditional on the drivers drawn (the tail has "
                f"{p['tail']}); *less safe* when the interval lies below zero.", "",
                table(["scenario", "plant", "P(step) difference", "collisions (gap / no gap)", "verdict"], lines), ""]
    return out
