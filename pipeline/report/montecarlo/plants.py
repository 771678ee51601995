"""The Monte-Carlo plants in words: which human each one is, its GP, its health, the folds' controllers."""

from pipeline.montecarlo.plants import CAR_FOLLOWING_KINDS
from pipeline.report.format import fmt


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
    model = plant.model
    return (model in GAP_MODELS or model in CAR_FOLLOWING_KINDS
            or (model == "population" and plant.population_drivers in GAP_MODELS))


def plants_text(mc, plants):
    """The plants as ``name`` (model, correlation, which human), ``; ``-separated: which driver each plant
    simulates, how persistent its deviation is and whether it answers the gap."""
    text = "; ".join(f"`{name}` ({d.model}, correlation {fmt(mc.get('correlation', name), 3)}, "
                     f"{'answers the gap' if answers_gap(d) else 'velocity only'})"
                     for name, d in plants.items())
    if any(answers_gap(d) for d in plants.values()):
        text += (". A human who *answers the gap* is the spacing model of the section above (identified from the "
                 "data, with a GP on its own discrepancies); a *velocity-only* human follows eq. (13) and never "
                 "answers the gap: those plants stay as the stress case")
    return text


def human_of(plants, plant):
    """``answers the gap`` or ``never answers the gap``: the human of ``plant`` (a ``montecarlo.plants`` entry)."""
    return "answers the gap" if answers_gap(plants[plant]) else "never answers the gap"


def plant_gp_text(g):
    if g.get("form") != "grid":
        return "The plant GP is evaluated exactly at every step."
    return (f"The plant GP's mean and variance are tabulated on a {g['spacing']} m/s grid and interpolated "
            "(bicubic; off the grid, `montecarlo.plant_gp.margin` lengthscales beyond the data, the GP's prior, "
            f"or the exact GP for a margin below 8): largest error at the probe states {g['mean_max_abs']:.1e} m/s "
            f"in the mean and {g['var_max_abs']:.1e} m^2/s^2 in the variance over the plant models.")
