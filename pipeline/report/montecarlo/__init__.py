"""Report section on the Monte-Carlo safety study: plants, controllers, the p_def sweep, speed limits.

:func:`section_montecarlo` composes the section from one module per part: the plants (:mod:`.plants`), a
table and its verdicts per scenario (:mod:`.scenarios`), the collisions (:mod:`.collisions`), the chance
constraint's calibration (:mod:`.calibration`), the controllers that know the human's answer to the gap
(:mod:`.knowing_gap`), the p_def trade-off (:mod:`.tradeoff`) and the HV's speed limit (:mod:`.speed_limit`).
Every number comes from the metrics files.
"""

from pipeline.report.format import fmt
from pipeline.report.montecarlo.calibration import chance_constraint_section
from pipeline.report.montecarlo.collisions import collisions_section
from pipeline.report.montecarlo.knowing_gap import knowing_the_gap_section
from pipeline.report.montecarlo.plants import plant_gp_text, plant_health_text, plants_text, pooled_folds_text
from pipeline.report.montecarlo.scenarios import scenario_answers, scenario_table
from pipeline.report.montecarlo.speed_limit import speed_limit_text
from pipeline.report.montecarlo.tradeoff import tradeoff_section


def section_montecarlo(mc, sweep, settings, mcp, pooled_folds=None):
    """The whole Monte-Carlo section: set-up, one table per scenario, the chance-constraint verdicts with the
    calibration, and the p_def sweep. Composes the part modules; all the numbers come from the metrics files,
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
