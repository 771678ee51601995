"""Monte-Carlo plants of real drivers: the car_following stage's fits and its IDM as closed-loop humans."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from pipeline.common import config
from pipeline.common.errors import PipelineError
from pipeline.hv import carfollowing as cf
from pipeline.hv.spacing import HumanModel, Spacing
from pipeline.hv.tf import HumanTF
from pipeline.montecarlo import plants
from pipeline.montecarlo import tasks as distribute
from pipeline.montecarlo.settings import MonteCarlo
from pipeline.mpc.plant import Plant
from pipeline.study.car_following.plants import discrete, driver_rows
from pipeline.study.car_following.settings import CarFollowingSettings
from pipeline.study.artifacts import PlantGP, plant_gp_form
from pipeline.study.plant_entry import PlantEntry
from helpers import make_gp

TF = HumanTF(K=1.0, Tz=2.0, gamma=0.9, Tw=2.5, Td=0.3)


@pytest.fixture(scope="module")
def params_default():
    """The repository's params.yaml."""
    return yaml.safe_load((Path(__file__).resolve().parents[1] / "params.yaml").read_text())


def idm_equilibrium(m, v):
    """IDM's equilibrium net gap at speed ``v`` behind a leader at the same speed (Treiber et al. 2000)."""
    return (m.s0 + v * m.T) / np.sqrt(1.0 - (v / m.v0) ** m.delta)


def test_an_idm_plant_settles_at_the_idm_equilibrium_gap_behind_a_steady_av():
    m = cf.IDM(v0=30.0, T=1.2, a_max=1.0, b=1.5, s0=2.0)
    plant = Plant(arx=None, gp=None, T=0.1, p_av=[0.0], p_h=-40.0, v_av=[12.0], follower=m)
    for _ in range(3000):     # 300 s: the AV at a constant 12 m/s
        plant.step([0.0])
    gap = plant.p_av[0, -1] - plant.p_h[0]
    assert plant.vh_actual[0] == pytest.approx(12.0, abs=1e-6)
    assert gap == pytest.approx(idm_equilibrium(m, 12.0), abs=1e-3)


def test_accelerations_are_the_free_runs_formula():
    m = cf.IDM(v0=25.0, T=1.1, a_max=0.8, b=1.7, s0=2.5)
    s, v, vl = np.array([8.0, 20.0, 0.5]), np.array([5.0, 10.0, 3.0]), np.array([6.0, 9.0, 0.0])
    star = m.s0 + np.maximum(0.0, v * m.T + v * (v - vl) / (2.0 * np.sqrt(m.a_max * m.b)))
    closed = m.a_max * (1.0 - (v / m.v0) ** 4 - (star / s) ** 2)
    np.testing.assert_allclose(cf.accelerations(m, s, v, vl), closed, rtol=1e-13)


def fake_fits(n, seed=0):
    """Per-driver spacing fits as :func:`pipeline.study.car_following.drivers.driver_fits` returns them."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        p = {"k_g": float(rng.uniform(0.1, 0.5)), "g0": float(rng.uniform(1.0, 6.0)), "h": float(rng.uniform(0.5, 2.5))}
        out.append({"pair": f"d{i:02d}", "parameters": p, "at_bound": {"h": "lower"} if i % 5 == 0 else {}})
    return out


def settings(params):
    return CarFollowingSettings.from_params(params)


def test_the_drivers_rows_flag_the_population_and_its_short_headway_tail(params_default):
    s = settings(params_default)
    drivers = fake_fits(40)
    identified = [i for i, d in enumerate(drivers) if not d["at_bound"]]
    rows, _ = driver_rows(drivers, identified, TF, s, 0.1, 15.0)
    gap = {drivers[i]["pair"]: drivers[i]["parameters"]["g0"] + 15.0 * drivers[i]["parameters"]["h"] for i in identified}
    expect_tail = set(sorted(gap, key=gap.get)[:4])   # 32 in the population: its 10 % of shortest gaps, 3.1 -> 4
    rows = {r["name"]: r for r in rows}
    assert {n for n, r in rows.items() if r["population"]} == {drivers[i]["pair"] for i in identified}
    assert {n for n, r in rows.items() if r["tail"]} == expect_tail
    # each row is that driver's spacing model discretised at the study's T (the plant's eq. 3 with the gap input)
    d = drivers[3]
    ref = HumanModel(TF, Spacing(**d["parameters"]), "lag").discretise(s.dt, s.pade_order)
    np.testing.assert_array_equal(rows[d["pair"]]["c"], ref.arx.c)
    np.testing.assert_array_equal(rows[d["pair"]]["s"], ref.s)
    assert rows[d["pair"]]["h"] == d["parameters"]["h"]


@pytest.fixture
def exported(tmp_path, monkeypatch, params_default):
    """A ``models/car_following_plants/`` of 20 drivers, its controllers and their GPs, in a scratch directory."""
    monkeypatch.chdir(tmp_path)
    s = settings(params_default)
    drivers = fake_fits(20, seed=1)
    identified = [i for i, d in enumerate(drivers) if not d["at_bound"]]
    rows, _ = driver_rows(drivers, identified, TF, s, 0.3, 15.0)
    doc = {"drivers": rows, "rho": 0.9, "idm": {"values": [20.0, 1.0, 1.0, 1.5, 2.0, 4.0]},
           "controllers": {"velocity": discrete(TF, s), "gap": discrete(HumanModel(TF, Spacing(0.2, 3.0, 1.2)), s)},
           "residuals": {"pooled": {"rho": 0.7}, "lodo": {}, "gap": {"pooled": {"rho": 0.6}, "lodo": {}}}}
    root = config.CAR_FOLLOWING_PLANTS
    for name in ("gp", "controller", "controller_gap"):
        (root / name).mkdir(parents=True)
        make_gp().save(root / name)
    (root / "drivers.json").write_text(json.dumps(doc))
    return doc


def monte_carlo(params, plant, dataset="ngsim"):
    p = json.loads(json.dumps(params))
    p["data"]["dataset"] = dataset
    p["montecarlo"]["plants"] = {"real": plant, "own": {"model": "own"}}
    return MonteCarlo.from_params(p)


def test_a_car_following_plant_draws_its_drivers_and_faces_the_controllers_of_the_same_export(exported,
                                                                                                params_default):
    repo = Path(__file__).resolve().parents[1]
    for path in (config.ARX_JSON, Path("reports/metrics/gp_choice.json")):   # what the study's own controller is
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text((repo / path).read_text())
    mc = monte_carlo(params_default, {"model": "car_following", "drivers": "tail", "correlation": "estimated"})
    folds = plants.plant_folds(mc, mc.plant("real"))
    tail = [r for r in exported["drivers"] if r["tail"]]
    assert [f for f, _, _ in folds] == [r["name"] for r in tail]
    velocity = exported["controllers"]["velocity"]
    assert all(c.c == tuple(velocity["c"]) and c.s is None and c.gp_dir.endswith("controller") for _, c, _ in folds)
    m = folds[0][2]
    assert (m.g0, m.h, m.s) == (tail[0]["g0"], tail[0]["h"], tuple(tail[0]["s"]))
    assert plants.plant_correlation(mc.plant("real")) == 0.9
    tasks = distribute.make_tasks(mc, "braking", "real", "nominal", 30)
    drawn = plants.population_draws(mc.seed, 30, len(folds))
    got = {i: f for t in tasks for i, f in zip(t.indices, t.rollout_folds)}
    assert got == {i: folds[d][0] for i, d in enumerate(drawn)}
    # the gap-predicting variant gets the export's spacing model and the rho of its GP's residuals
    gap = distribute.make_tasks(mc, "braking", "real", "gp_ar1_gap", 30)
    assert {t.controller_model.g0 for t in gap} == {exported["controllers"]["gap"]["g0"]}
    assert {t.settings.residual_rho for t in gap} == {0.6}
    assert {t.settings.residual_rho for t in distribute.make_tasks(mc, "braking", "real", "gp_ar1", 30)} == {0.7}
    idm = plants.plant_folds(mc, PlantEntry.of("idm", {"model": "car_following_idm"}))
    assert idm[0][2].car_following() == cf.IDM(20.0, 1.0, 1.0, 1.5, 2.0, 4.0) and idm[0][2].gp_dir is None
    # a batch of the drawn drivers runs, each its own human (the GP the export wrote)
    res = distribute.run_task(dataclasses.replace(tasks[0], indices=tasks[0].indices[:3],
                                                  mixed=tasks[0].mixed[:3] if tasks[0].mixed else None,
                                                  duration=3.0, exclude_start=1.0))
    assert res.gaps.shape[0] == 3 and np.all(np.isfinite(res.gaps))


def test_a_plant_listed_for_other_datasets_is_left_out(params_default):
    mc = monte_carlo(params_default, {"model": "car_following", "datasets": ["ngsim"]}, dataset="default")
    assert "real" not in mc.plants and mc.skipped_plants == {"real": ["ngsim"]}
    with pytest.raises(PipelineError, match="no plant 'real'"):
        mc.plant("real")
    assert "real" in monte_carlo(params_default, {"model": "car_following", "datasets": ["ngsim"]}).plants
    with pytest.raises(PipelineError, match="montecarlo.plants.real.datasets names ngsm, not in data.datasets"):
        monte_carlo(params_default, {"model": "car_following", "datasets": ["ngsm"]})


def test_a_plant_entry_is_typed_at_the_edge_and_a_bad_key_is_a_one_line_error(params_default):
    """The entries the stages read are PlantEntry records: a key left out keeps the code's default (correlation
    0, a population drawn from the gap-answering fits, every dataset); a misspelt key, a missing model or an
    unknown model is refused by MonteCarlo.from_params with one line naming the entry."""
    from pipeline.study.plant_jobs import PlantModels

    got = monte_carlo(params_default, {"model": "population"}, dataset="default").plant("real")
    assert got == PlantEntry("population", 0.0, None, None) and got.population_drivers == "lodo_gap"
    assert got.runs_on("default") and not PlantEntry.of("x", {"model": "own", "datasets": ["ngsim"]}).runs_on("g1")
    for entry, message in (({"model": "own", "corelation": 0.5}, "montecarlo.plants.real: unknown key\\(s\\) corelation"),
                           ({"correlation": 0.5}, "montecarlo.plants.real: needs a model"),
                           ({"model": "lod"}, "montecarlo.plants.real: model 'lod'; use one of own, ")):
        with pytest.raises(PipelineError, match=message) as e:
            monte_carlo(params_default, entry, dataset="default")
        assert "\n" not in str(e.value) and str(e.value).startswith("params.yaml: ")
        p = json.loads(json.dumps(params_default))
        p["montecarlo"]["plants"] = {"real": entry}
        with pytest.raises(PipelineError, match=message):   # plant_models reads the same entries
            PlantModels.from_params(p)


def test_the_plant_gp_and_the_fixed_configurations_are_typed_at_the_edge(params_default):
    """montecarlo.plant_gp is a PlantGP with the section's values (halvings 2 when left out); a grid without its
    spacing, a misspelt key, an unknown key in compare.like_for_like or bench.scale: one-line errors."""
    mc = monte_carlo(params_default, {"model": "own"}, dataset="default")
    section = params_default["montecarlo"]["plant_gp"]
    assert mc.plant_gp == PlantGP(section["form"], section["spacing"], section["tolerance"], section["halvings"],
                                  section["margin"])
    assert plant_gp_form({"form": "grid", "spacing": 0.2, "margin": 8.0}).halvings == 2
    for form, message in (({"form": "grid", "margin": 8.0}, "a grid needs spacing"),
                          ({"form": "exact", "spacin": 0.2}, "unknown key\\(s\\) spacin"),
                          ({"form": "table"}, "form = 'table'; use one of grid, exact")):
        with pytest.raises(PipelineError, match=message) as e:
            plant_gp_form(form)
        assert "\n" not in str(e.value) and str(e.value).startswith("params.yaml: montecarlo.plant_gp")
    like = mc.compare.like_for_like
    assert (like.scenario, like.plant, like.profile) == tuple(params_default["montecarlo"]["compare"]["like_for_like"][k]
                                                             for k in ("scenario", "plant", "profile"))
    assert mc.bench.scale.rollouts == params_default["montecarlo"]["bench"]["scale"]["rollouts"]
    p = json.loads(json.dumps(params_default))
    p["montecarlo"]["bench"]["scale"]["controler"] = "gp"
    with pytest.raises(PipelineError, match="montecarlo.bench.scale: unknown key\\(s\\) controler"):
        _ = MonteCarlo.from_params(p).bench   # read when a stage asks


def test_a_missing_export_is_a_one_line_error(tmp_path, monkeypatch, params_default):
    monkeypatch.chdir(tmp_path)
    mc = monte_carlo(params_default, {"model": "car_following"})
    with pytest.raises(PipelineError, match="car_following_plants/drivers.json: missing"):
        plants.car_following_folds(mc.plant("real"))


def test_the_paired_comparison_pairs_rollouts_by_index(params_default):
    import pandas as pd

    from pipeline.montecarlo.outputs import paired

    mc = monte_carlo(params_default, {"model": "own"})
    rng = np.random.default_rng(4)
    base = rng.uniform(0.5, 1.0, 50)
    rows = []
    for c, share in (("gp_ar1", base), ("gp_ar1_gap", base - 0.1 * (np.arange(50) % 2))):
        for i in rng.permutation(50):   # any order: the rollouts pair by index
            rows.append({"scenario": "braking", "plant": "real", "controller": c, "rollout": i,
                         "frac_steps_gap_ok": share[i], "collision": bool(c == "gp_ar1" and i == 3)})
    out = paired(pd.DataFrame(rows), mc)["braking"]["real"]
    assert out["difference"]["value"] == pytest.approx(-0.05, abs=1e-12)
    assert out["less_safe"] and out["difference"]["ci_high"] < 0.0
    assert out["collisions"] == {"gp_ar1_gap": 0, "gp_ar1": 1} and out["rollouts"] == 50


def test_the_ngsim_safety_table_reads_every_real_plant_row_and_verdict_from_the_committed_metrics(params_default):
    """The report's NGSIM safety part against the full set's committed metrics (reports/ngsim/)."""
    from pipeline.report.car_following import safety
    from pipeline.report.format import Metrics, ci

    repo = Path(__file__).resolve().parents[1]
    m, mc = Metrics(repo / "reports/ngsim/car_following.json"), Metrics(repo / "reports/ngsim/montecarlo.json")
    p = json.loads(json.dumps(params_default))
    p["data"]["dataset"] = "ngsim"
    settings = MonteCarlo.from_params(p)
    text = "\n".join(safety(m, mc, settings))
    real = [k for k, v in settings.plants.items() if v.model in plants.CAR_FOLLOWING_KINDS]
    assert real == ["real_population", "real_tail", "real_idm"]
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and ln.count("|") == 9]
    assert len(rows) == 1 + len(settings.scenarios) * len(real) * len(settings.controllers)   # and the header
    for scenario in settings.scenarios:
        for plant in real:
            for c in settings.controllers:
                r = mc.get("results", scenario, plant, c)
                if plant == "real_idm":   # one deterministic loop repeated: its figures without intervals
                    assert r["p_step_gap_ok"]["ci_low"] == r["p_step_gap_ok"]["ci_high"]
                    cells = f"{100 * r['collision_rate']['value']:.1f} % | {r['p_step_gap_ok']['value']:.3f} |"
                else:
                    cells = f"{ci(r['collision_rate'], 1, pct=True)} | {ci(r['p_step_gap_ok'], 3)} |"
                assert f"| {scenario} | {plant} | {c} | {cells}" in text
            cmp = mc.get("gap_prediction", scenario, plant)
            verdict = "less safe" if cmp["less_safe"] else "not less safe"
            row = [ln for ln in text.splitlines() if ln.startswith(f"| {scenario} | {plant} | {ci(cmp['difference'], 4)} |")]
            assert len(row) == 1 and row[0].endswith(f"| {verdict} |"), row
