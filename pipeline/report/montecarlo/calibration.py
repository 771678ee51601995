"""The chance constraint's calibration: how often the HV goes beyond the predicted margin, stage by stage."""

from pipeline.common import config
from pipeline.report.format import figure, fmt, table
from pipeline.report.montecarlo.speed_limit import speed_limit_comparison


CALIBRATION_HEADER = ["scenario", "plant", "controller", "beyond i=1", "i=5", "i=10", "coverage i=1", "i=5", "i=10",
                      "rmse i=1", "i=5", "i=10"]


CALIBRATION_STAGES = (0, 4, 9)    # indices of horizon stages 1, 5 and 10 (0.1, 0.5 and 1 s ahead)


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
