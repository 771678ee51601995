"""The HV's speed limit and the AVs held at v_max: what the rollouts' speeds say."""

from pipeline.report.format import ci, fmt, table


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
