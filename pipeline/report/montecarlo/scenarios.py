"""One table per scenario (plant x controller) and each GP controller's verdict against p_def."""

from pipeline.common import config
from pipeline.report.format import ci, figure, table
from pipeline.report.montecarlo.speed_limit import at_limit_text, at_v_max


SCENARIO_HEADER = ["plant", "controller", "collision rate", "P(step) gap >= Delta", "P(run)", "min gap p5 m",
                   "min gap median m", "AV1 distance m", "AVs at v_max", "slack (sum)"]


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
