"""The driver population: each driver's fits as a table, and the Monte-Carlo plant that draws drivers."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.hv.arx import ARX
from pipeline.montecarlo import plants
from pipeline.montecarlo.stats import cluster_estimate
from pipeline.study.artifacts import PlantGP
from pipeline.study.plant_entry import PlantEntry
from pipeline.study.population import describe, driver_table

DRIVERS = ["A", "B", "C", "D"]
RUNS = {d: [f"run{k}_{d}" for k in range(3)] for d in DRIVERS}


def layout(root):
    """models/plants as plant_models writes it: each fold's controller on the other drivers' runs, each
    driver's own spacing model + GP on its runs (``summary.json`` records the runs of every model)."""
    models = {}
    for d in DRIVERS:
        for name, runs, extra in ((f"lodo/{d}/controller", [r for o in DRIVERS if o != d for r in RUNS[o]], {}),
                                  (f"lodo_gap/{d}", RUNS[d], {"s": [0.01, 0, 0, 0], "g0": 5.0, "h": 1.2})):
            (root / name).mkdir(parents=True)
            (root / name / "arx.json").write_text(json.dumps({"c": [-0.9, 0, 0, 0], "b": [0.1, 0, 0, 0], **extra}))
            models[name] = {"runs": runs}
    (root / "summary.json").write_text(json.dumps({"drivers": DRIVERS, "models": models}))
    return models


def test_population_rollouts_meet_held_out_drivers_only(tmp_path, monkeypatch):
    models = layout(tmp_path)
    monkeypatch.setattr(plants, "PLANTS", tmp_path)
    mc = SimpleNamespace(plant_gp=PlantGP("exact"),
                         closed_loop=SimpleNamespace(arx=lambda: ARX(c=(-0.9, 0, 0, 0), b=(0.1, 0, 0, 0)),
                                                     controller_gp="sparse"))
    folds = plants.plant_folds(mc, PlantEntry.of("population", {"model": "population", "drivers": "lodo_gap"}))
    draws = plants.population_draws(7, 800, len(folds))
    for i, f in enumerate(draws):
        driver, controller, plant = folds[f]
        assert not set(models[controller.name]["runs"]) & set(RUNS[driver]), (i, driver)   # never trained on it
        assert set(models[plant.name]["runs"]) <= set(RUNS[driver]) and plant.spacing() is not None
    counts = np.bincount(draws, minlength=len(DRIVERS))
    assert counts.min() > 800 / 4 - 4 * np.sqrt(800 * 3 / 16)                   # uniform: within 4 sd of 200
    assert plants.population_draws(7, 100, len(folds)) == draws[:100]           # rollout i meets the same driver
    assert plants.population_draws(8, 100, len(folds)) != draws[:100]
    with pytest.raises(Exception, match="drivers"):
        plants.plant_folds(mc, PlantEntry.of("population", {"model": "population", "drivers": "everyone"}))


def test_interval_over_drivers_is_wider_than_over_rollouts_when_drivers_differ():
    from pipeline.montecarlo.stats import estimate

    rng = np.random.default_rng(0)
    level = {"A": 0.99, "B": 0.97, "C": 0.90}                  # three drivers, 60 rollouts each
    x = np.concatenate([np.clip(level[d] + 0.01 * rng.normal(size=60), 0, 1) for d in level])
    g = np.repeat(list(level), 60)
    by_driver, by_rollout = cluster_estimate(x, g, seed=0), estimate(x, np.mean, seed=0)
    assert by_driver["groups"] == 3 and by_driver["value"] == pytest.approx(x.mean())
    assert by_driver["ci_high"] - by_driver["ci_low"] > 3 * (by_rollout["ci_high"] - by_rollout["ci_low"])
    # the resamples are means over whole drivers: the extremes are the worst and the best driver alone
    assert by_driver["ci_low"] >= x[g == "C"].mean() - 1e-12 and by_driver["ci_high"] <= x[g == "A"].mean() + 1e-12


def test_driver_table_and_its_summary():
    tf = {d: {"tf": {"K": 1.0, "Tz": 2.0 + i, "gamma": 0.5, "Tw": 3.0, "Td": 0.1 * (i + 1)}} for i, d in enumerate(DRIVERS)}
    spacing = {d: {"model": {"k_g": 0.05 * (i + 1), "g0": 10.0, "h": 1.0}} for i, d in enumerate(DRIVERS[:3])}
    rho = {d: {"rho": 0.9} for d in DRIVERS}
    t = driver_table(tf, spacing, rho)
    assert list(t.index) == DRIVERS and list(t.columns) == ["K", "Tz", "gamma", "Tw", "Td", "k_g", "g0", "h", "rho"]
    s = describe(t)
    assert s["Tz"]["mean"] == pytest.approx(3.5) and s["Tz"]["sd"] == pytest.approx(np.std([2, 3, 4, 5], ddof=1))
    assert s["k_g"]["n"] == 3 and s["k_g"]["median"] == pytest.approx(0.10)      # D has no spacing fit
