"""Car-following pairs (NGSIM I-80) as a dataset, the comparison models and the free runs from a recorded state.

References: the published calibrations of the NGSIM I-80 benchmark (``published/`` beside its pairs: the toolkit's
IDM and Gipps on the published parameters give the published per-pair RMSEs), IDM's equilibrium gap in closed
form, and a known ground truth for the calibration.
"""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers import REPO

from pipeline.common.errors import DataError
from pipeline.data.pairs import read_pairs, read_published
from pipeline.hv import carfollowing as cf
from pipeline.hv.arx import free_run_columns
from pipeline.hv.pairs import PairBatch, calibrate, human_free_run, scores, summary
from pipeline.hv.spacing import HumanModel, Spacing
from pipeline.hv.tf import HumanTF

FT = 0.3048


def ngsim_path():
    for cand in (os.environ.get("NGSIM_I80"), REPO.parent / "shared" / "data" / "ngsim_i80"):
        if cand and (Path(cand) / "manifest.csv").is_file():
            return Path(cand)
    return None


@pytest.fixture(scope="module")
def ngsim():
    path = ngsim_path()
    if path is None:
        pytest.skip("the NGSIM I-80 pair folder not found (set NGSIM_I80, or place it at ../shared/data/ngsim_i80)")
    return path


@pytest.fixture(scope="module")
def ngsim_test(ngsim):
    runs = read_pairs(ngsim)
    return PairBatch.from_runs([(r.run_id, r.frame) for r in runs if r.split == "test"])


@pytest.mark.parametrize("model, objective, per_pair", [("idm", "sample_spacing", 0.01), ("idm", "phase", 0.01),
                                                       ("gipps", "phase", 0.02)])
def test_the_toolkit_models_on_the_published_parameters_give_the_published_rmse(ngsim, ngsim_test, model, objective,
                                                                                per_pair):
    pub = read_published(ngsim)[model]
    m = cf.MODELS[model](**pub["theta"][objective])
    gap, speed = cf.free_run(m, ngsim_test.v_leader, ngsim_test.p_leader, ngsim_test.x0, ngsim_test.v0,
                             ngsim_test.lengths, 0.1)
    rows = scores(gap, speed, ngsim_test)
    published = pub["per_pair"][objective]
    worst = max(abs(r["spacing_rmse"] - published[r["pair"]]) for r in rows)
    assert worst < per_pair, worst
    mean = summary(rows)["spacing_rmse_mean"]
    target = pub["test_aggregate"][objective]["spacing_rmse_mean"]
    assert abs(mean / target - 1.0) < 0.03 and abs(mean / target - 1.0) < 1e-3, (mean, target)
    assert summary(rows)["collision_free"] == 1.0


def test_ngsim_pairs_are_read_in_metres_with_the_net_gap(ngsim):
    man = pd.read_csv(ngsim / "manifest.csv")
    runs = read_pairs(ngsim)
    assert len(runs) == len(man) and sum(r.split == "test" for r in runs) == int((man.split == "test").sum())
    assert len({r.driver for r in runs}) == len(runs)        # one driver per pair
    r = runs[0]
    raw = pd.read_csv(ngsim / man.path.iloc[0])
    assert np.allclose(r.frame.p_leader - r.frame.p_follower, raw.spacing * FT, atol=1e-9)
    assert np.allclose(r.frame.v_follower, raw.v_follower * FT) and np.allclose(r.frame.a_leader, raw.a_leader * FT)


def pair_frame(n=300, dt=0.1, v=8.0, gap=12.0, length=15.0):
    """A pair in feet: a leader at a constant speed ``v`` (m/s) and a follower ``gap`` (m, net) behind it."""
    t = 100.0 + np.arange(n) * dt
    vf = np.full(n, v / FT)
    xf = 50.0 + vf * (t - t[0])
    xl = xf + gap / FT + length
    return pd.DataFrame({"t": t, "x_follower": xf, "v_follower": vf, "a_follower": 0.0, "x_leader": xl,
                         "v_leader": vf, "a_leader": 0.0, "leader_length": length, "spacing": xl - xf - length,
                         "dv": 0.0})


def pair_folder(tmp_path, frames, splits=None):
    folder = tmp_path / "pairs"
    rows = []
    for i, f in enumerate(frames):
        rel = f"{'train' if i else 'test'}/pair_{i}.csv"
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        f.to_csv(folder / rel, index=False)
        rows.append({"src": "final_I80_trajectories-0400pm-0415pm", "follower": 10 + i, "leader": 100 + i,
                     "units": "ft", "split": (splits or {}).get(i, "train" if i else "test"), "path": rel})
    pd.DataFrame(rows).to_csv(folder / "manifest.csv", index=False)
    return folder


def test_a_pair_folder_becomes_runs_with_their_manifest_splits(tmp_path):
    runs = read_pairs(pair_folder(tmp_path, [pair_frame(), pair_frame(gap=20.0)]))
    assert [r.split for r in runs] == ["test", "train"] and runs[1].driver == "0400pm-0415pm_f11"
    assert np.allclose(runs[1].frame.p_leader - runs[1].frame.p_follower, 20.0)
    assert np.allclose(runs[1].frame.v_leader, 8.0) and runs[1].frame.time.iloc[0] == 100.0


@pytest.mark.parametrize("case, words", [
    ("speed", "not in ft"),
    ("negative_gap", "negative in"),
    ("rate", "different units"),
    ("spacing", "column 'spacing' differs"),
])
def test_a_pair_in_a_wrong_unit_is_refused_with_one_line_naming_the_file(tmp_path, case, words):
    f = pair_frame()
    if case == "speed":          # km/h read as ft/s: 8 m/s is 28.8 "ft/s" ... make it m/s * 100
        f[["v_follower", "v_leader"]] *= 100.0
        f["x_follower"] = 50.0 + f.v_follower * (f.t - f.t.iloc[0])
        f["x_leader"] = f.x_follower + 40.0 + 15.0
        f["spacing"] = f.x_leader - f.x_follower - 15.0
    elif case == "negative_gap":  # the leader's length in inches
        f["leader_length"] = 15.0 * 12.0
        f["spacing"] = f.x_leader - f.x_follower - f.leader_length
    elif case == "rate":          # positions in metres, velocities in feet
        f["x_follower"] *= FT
        f["x_leader"] = f.x_follower + 12.0 + 15.0
        f["spacing"] = f.x_leader - f.x_follower - 15.0
    else:
        f["spacing"] = f.spacing * FT
    folder = pair_folder(tmp_path, [f, pair_frame()])
    with pytest.raises(DataError) as e:
        read_pairs(folder)
    msg = str(e.value)
    assert "\n" not in msg and "pair_0.csv" in msg and words in msg, msg


def test_a_pair_without_positions_is_velocity_only_with_one_warning(tmp_path, caplog):
    f = pair_frame().drop(columns=["x_leader", "spacing"])
    runs = read_pairs(pair_folder(tmp_path, [f, pair_frame()]))
    assert "p_leader" not in runs[0].frame and "p_leader" in runs[1].frame
    lines = [r.getMessage() for r in caplog.records if "velocity only" in r.getMessage()]
    assert len(lines) == 1 and "pair_0.csv" in lines[0]


def test_a_model_started_from_its_recorded_steady_state_stays_there():
    """From rest the histories are zero; from a recorded state at speed behind a leader at that speed and at the
    model's own equilibrium gap, a gap-keeping human (K = 1) keeps both, to rounding."""
    model = HumanModel(HumanTF(K=1.0, Tz=1.0, gamma=0.8, Tw=1.5, Td=0.5), Spacing(k_g=0.2, g0=3.0, h=1.2))
    d = model.discretise(0.1)
    n, v0 = 400, 9.0
    gap0 = 3.0 + 1.2 * v0
    vl = np.full((n, 1), v0)
    pl = 100.0 + gap0 + v0 * 0.1 * np.arange(n)[:, None]
    v, p = free_run_columns(d.arx.c, d.arx.b, vl, s=d.s, g0=3.0, h=1.2, p_leader=pl, p_h0=100.0, dt=0.1,
                            v_h0=v0, v_l0=v0, floor=0.0)
    assert np.max(np.abs(v - v0)) < 1e-9 and np.max(np.abs(pl - p - gap0)) < 1e-9
    rest, _ = free_run_columns(d.arx.c, d.arx.b, vl, s=d.s, g0=3.0, h=1.2, p_leader=pl, p_h0=100.0, dt=0.1)
    assert rest[0, 0] == 0.0 and abs(rest[1, 0]) < v0      # from rest it has to speed up first


def synthetic_batch(seed, pairs=3, n=400):
    rng = np.random.default_rng(seed)
    runs = []
    truth = cf.IDM(v0=20.0, T=1.3, a_max=1.2, b=2.0, s0=2.5)
    for j in range(pairs):
        t = np.arange(n) * 0.1
        vl = np.clip(7.0 + 3.0 * np.sin(t / (4.0 + j)) + rng.normal(0, 0.05, n).cumsum() * 0.1, 0.0, None)
        pl = 40.0 + np.concatenate([[0.0], np.cumsum(0.05 * (vl[1:] + vl[:-1]))])
        frame = pd.DataFrame({"v_leader": vl, "p_leader": pl, "v_follower": np.full(n, 7.0),
                              "p_follower": np.full(n, 40.0 - 12.0)})
        b = PairBatch.from_runs([("x", frame)])
        gap, speed = cf.free_run(truth, b.v_leader, b.p_leader, b.x0, b.v0, b.lengths, 0.1)
        frame["v_follower"] = speed[:, 0]
        frame["p_follower"] = pl - gap[:, 0]
        runs.append((f"pair{j}", frame))
    return truth, PairBatch.from_runs(runs)


def test_a_pooled_calibration_recovers_the_idm_that_drove_the_pairs():
    truth, batch = synthetic_batch(0)
    bounds = [cf.IDM.BOUNDS[n] for n in cf.names(cf.IDM)]

    def sim(x, b):
        return cf.free_run(cf.from_array(cf.IDM, x), b.v_leader, b.p_leader, b.x0, b.v0, b.lengths, 0.1)

    x, value, _ = calibrate(sim, bounds, batch, objective="spacing", aggregate="pooled", seed=1, maxiter=40)
    assert value < 0.05                                          # metres of gap, the truth scores 0
    fit = dict(zip(cf.names(cf.IDM), x))
    assert abs(fit["T"] - truth.T) < 0.05 and abs(fit["s0"] - truth.s0) < 0.3, fit


def test_the_spacing_model_free_run_is_eq_1_and_the_spacing_response_on_the_one_recursion():
    """``human_free_run`` with k_g = 0 and no anchor equals eq. (3) as printed, run on deviations from the
    starting speed (linearity, K = 1) and clipped nowhere (a leader that never stops)."""
    _, batch = synthetic_batch(2, pairs=2)
    tf = HumanTF(K=1.0, Tz=2.0, gamma=0.7, Tw=2.0, Td=0.6)
    gap, speed = human_free_run(HumanModel(tf), batch, 0.1)
    arx = tf.discretise(0.1)
    for j, n in enumerate(batch.lengths):
        dev = arx.simulate(batch.v_leader[:n, j] - batch.v0[j]) + batch.v0[j]
        assert np.max(np.abs(speed[:n, j] - dev)) < 1e-9


def test_import_pairs_copies_a_subset_and_selects_it_and_refuses_a_bad_folder(tmp_path):
    from helpers import run_cli

    work = tmp_path / "work"
    (work / "data_raw").mkdir(parents=True)
    shutil.copy(REPO / "params.yaml", work / "params.yaml")
    frames = [pair_frame(gap=10.0 + i) for i in range(6)]
    folder = pair_folder(tmp_path, frames, splits={0: "test", 1: "test"})
    (folder / "published").mkdir()
    (folder / "published" / "summary_idm.json").write_text(json.dumps({"theta": {}, "test_aggregate": {}}))
    out = run_cli(work, "import-pairs", str(folder), "--pairs", "3")
    assert out.returncode == 0, out.stderr
    man = pd.read_csv(work / "data_raw" / "ngsim_i80" / "manifest.csv")
    assert sorted(man.split) == ["test", "train", "train"]
    assert (work / "data_raw" / "ngsim_i80" / "published" / "summary_idm.json").is_file()
    assert yaml.safe_load((work / "params.yaml").read_text())["data"]["dataset"] == "ngsim"
    before = sorted(p.relative_to(work).as_posix() for p in (work / "data_raw").rglob("*"))
    bad = pair_frame()
    bad["leader_length"] = 15.0 * 12.0
    bad["spacing"] = bad.x_leader - bad.x_follower - bad.leader_length
    folder2 = pair_folder(tmp_path / "b", [pair_frame(), bad])
    out = run_cli(work, "import-pairs", str(folder2))
    assert out.returncode == 1 and "pair_1.csv" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert "Traceback" not in out.stderr
    assert sorted(p.relative_to(work).as_posix() for p in (work / "data_raw").rglob("*")) == before


class _ZeroGP:
    """A GP whose mean and variance are zero everywhere: the GP-corrected model is the model itself."""

    def predict(self, a, include_noise=False):
        n = len(a)
        return np.zeros(n), np.zeros(n)


def test_the_band_of_a_gp_that_corrects_nothing_is_the_models_free_run():
    from pipeline.study.car_following.band import Population, gap_band

    _, batch = synthetic_batch(3, pairs=2)
    model = HumanModel(HumanTF(K=1.0, Tz=0.5, gamma=1.2, Tw=0.8, Td=0.3), Spacing(k_g=0.2, g0=2.0, h=1.3))
    gap, _ = human_free_run(model, batch, 0.1, anchor=0.3)
    for j, n in enumerate(batch.lengths):
        pop = Population([model], 0.1, anchor=0.3)
        lo, hi = gap_band(_ZeroGP(), 0.9, pop, batch, j, 5, 0.95, np.random.default_rng(0), 0.1)
        assert np.max(np.abs(lo - gap[:n, j])) < 1e-9 and np.max(np.abs(hi - gap[:n, j])) < 1e-9


def test_import_pairs_refuses_two_pairs_of_one_follower_as_ingest_would(tmp_path):
    from helpers import run_cli

    work = tmp_path / "work"
    (work / "data_raw").mkdir(parents=True)
    shutil.copy(REPO / "params.yaml", work / "params.yaml")
    folder = pair_folder(tmp_path, [pair_frame(), pair_frame(gap=15.0)])
    man = pd.read_csv(folder / "manifest.csv")
    man["follower"] = 10
    man.to_csv(folder / "manifest.csv", index=False)
    out = run_cli(work, "import-pairs", str(folder))
    assert out.returncode == 1 and "same follower" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert not (work / "data_raw" / "ngsim_i80").exists()


def test_the_ar1_interval_covers_the_true_mean_at_its_level():
    """Known ground truth: the mean of AR(1) noise (rho 0.9) is zero; the naive interval would cover far less."""
    from pipeline.hv.pairs import interval_ar1

    rng = np.random.default_rng(11)
    hits, naive = 0, 0
    reps, n, rho = 400, 2000, 0.9
    for _ in range(reps):
        e = np.empty(n)
        e[0] = rng.standard_normal()
        for k in range(1, n):
            e[k] = rho * e[k - 1] + np.sqrt(1 - rho * rho) * rng.standard_normal()
        mu = e.mean()                        # least squares of y = mu + e; residuals e - mu, Jacobian ones
        low, high, _, _ = interval_ar1(np.ones((n, 1)), e - mu, np.array([mu]), np.array([-9.0]), np.array([9.0]))
        hits += low[0] <= 0.0 <= high[0]
        naive += abs(mu) <= 1.96 * np.std(e - mu) / np.sqrt(n)
    assert 0.92 <= hits / reps <= 0.98
    assert naive / reps < 0.6
