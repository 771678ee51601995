"""Report section on the drivers as a population: their fitted parameters, and safety over drivers."""

from pipeline.report.format import figure, fmt, table
from pipeline.study.population import UNITS


def supports(n):
    """What ``n`` drivers support, in one sentence."""
    if n < 5:
        return (f"With {n} drivers the interval over drivers can only span what {n} draws of them do: it says how "
                "much these drivers differ, not how a new driver would fare.")
    if n < 30:
        return (f"{n} drivers give a rough interval over drivers: read it as the spread among drivers like these, "
                "not yet as a population's.")
    return f"{n} drivers: the interval over drivers is a population's (of drivers like these)."


def population_rows(res, plants, controllers):
    """One row per scenario x population plant x controller: P(step) over rollouts and over drivers, collisions."""
    rows = []
    for scenario, ps in res.items():
        for plant in plants:
            for c in controllers:
                x = ps.get(plant, {}).get(c)
                if x is None or "over_drivers" not in x:
                    continue
                q, d = x["p_step_gap_ok"], x["over_drivers"]
                rows.append([scenario, plant, c, f"{q['value']:.3f} [{q['ci_low']:.3f}, {q['ci_high']:.3f}]",
                             f"[{d['p_step_gap_ok']['ci_low']:.3f}, {d['p_step_gap_ok']['ci_high']:.3f}]",
                             f"{100 * x['collision_rate']['value']:.1f} %",
                             f"[{100 * d['collision_rate']['ci_low']:.1f}, {100 * d['collision_rate']['ci_high']:.1f}] %",
                             str(d["p_step_gap_ok"]["groups"])])
    return rows


def section_population(pop, mc, plants, controllers, figure_path):
    """The section: the drivers' parameters (summary table, figure) and the ``population`` plant's safety figures."""
    summary, n = pop.get("summary"), pop.get("drivers")
    stats_rows = [[k, UNITS[k], str(s["n"]), fmt(s["mean"], 3), fmt(s["sd"], 3), fmt(s["min"], 3), fmt(s["median"], 3),
                   fmt(s["max"], 3), fmt(pop.get("pooled").get(k), 3) if k in pop.get("pooled") else "-"]
                  for k, s in summary.items()]
    pop_plants = [p for p, d in plants.items() if d.model == "population"]
    rows = population_rows(mc.get("results"), pop_plants, controllers)
    parts = ["## The drivers as a population", "",
             f"Each of the {n} drivers' own fits (eq. (1) from `identify`, the spacing response k_g, g0, h from "
             "`identify_spacing`, the AR(1) coefficient rho of its deviation from the controller's GP), summarised over "
             "the drivers (`reports/metrics/population.json`). " + supports(n), "",
             table(["parameter", "unit", "drivers", "mean", "sd", "min", "median", "max", "pooled fit"], stats_rows), "",
             figure(figure_path, "each driver's fitted parameters"), ""]
    if rows:
        parts += ["**Safety over drivers** (`population` plants: each rollout draws one of the drivers at random and "
                  "meets that driver's own fitted model against the controller of the fold that held the driver out). "
                  "The first interval is over rollouts, as in the tables above; the second over drivers (a bootstrap "
                  "that resamples whole drivers), which is the one a claim about drivers needs.", "",
                  table(["scenario", "plant", "controller", "P(step) [over rollouts]", "P(step) over drivers",
                         "collisions", "collisions over drivers", "drivers"], rows), ""]
    return "\n".join(parts)
