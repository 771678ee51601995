"""Stage ``population``: the drivers' fitted parameters as a distribution -> reports/metrics/population.json.

Gathers each driver's fits (:mod:`pipeline.study.population`: eq. (1) from ``identify``, the spacing
response from ``identify_spacing``, the deviation's AR(1) coefficient from ``plant_models``), writes
their summary statistics over the drivers and the table itself to ``reports/metrics/population.json``,
and one panel per parameter (each driver a tick, the pooled fit a line) to
``reports/figures/population/drivers.png``.  The Monte Carlo's ``population`` plant draws its humans
from these drivers' own fitted models (:mod:`pipeline.montecarlo.plants`).
"""

import json

from pipeline.common import config
from pipeline.common.atomic import Staged
from pipeline.study.artifacts import PLANTS, POPULATION_FIGURE, POPULATION_METRICS
from pipeline.study.population import UNITS, describe, driver_table



def main(params):
    tf = json.loads(config.TF_JSON.read_text())
    spacing = json.loads(config.SPACING_JSON.read_text()) if config.SPACING_JSON.exists() else {}
    residuals = json.loads((PLANTS / "residuals.json").read_text())
    table = driver_table(tf["drivers"], spacing.get("drivers") if spacing.get("fitted") else None,
                         residuals.get("drivers"))
    pooled = dict(tf["fitted"])
    if spacing.get("fitted"):
        pooled.update({k: v for k, v in spacing["pooled"]["model"].items() if k in ("k_g", "g0", "h")})
    pooled["rho"] = residuals["pooled"]["rho"]
    metrics = {"drivers": len(table), "summary": describe(table), "pooled": pooled,
               "table": {d: {k: (None if v != v else v) for k, v in row.items()} for d, row in table.iterrows()},
               "sources": {"tf": str(config.TF_JSON), "spacing": str(config.SPACING_JSON),
                           "rho": f"{PLANTS / 'residuals.json'} (drivers)"}}
    from pipeline.report import figures as plots

    with Staged() as out:
        plots.save(plots.driver_population(table, pooled, UNITS), out.path(POPULATION_FIGURE))
        out.json(POPULATION_METRICS, metrics)
    return metrics
