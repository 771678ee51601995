"""The p_def sweep: the safety-efficiency trade-off of the GP-MPC, one track per controller and plant."""

from pipeline.common import config
from pipeline.report.format import ci, figure, fmt, table
from pipeline.report.montecarlo.plants import human_of
from pipeline.report.montecarlo.speed_limit import at_limit_text, at_v_max


SWEEP_HEADER = ["controller", "P(step)", "min gap p5 m", "AV1 distance m", "AVs at v_max", "collision rate"]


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
