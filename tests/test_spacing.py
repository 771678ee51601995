"""The human who answers to the gap (pipeline/hv/spacing.py, identify_spacing.py)."""

import numpy as np
import pytest
import scipy.signal

from pipeline import paper
from pipeline.hv.arx import recursion
from pipeline.hv.identify import output_error
from pipeline.hv.identify_spacing import Batch, GapTrace, fit_spacing, scores
from pipeline.hv.simulator import G1_LIKE_PROFILES, lead_speed
from pipeline.hv.spacing import HumanModel, Spacing
from pipeline.hv.tf import HumanTF

EQ11 = HumanTF(**paper.EQ11)
DT = 0.1
SPACED = HumanModel(HumanTF(K=1.0, Tz=2.5, gamma=1.2, Tw=1.8, Td=0.9), Spacing(k_g=0.2, g0=6.0, h=1.5))


def leader(profile=1, n=1800, seed=0):
    """A G1-like leader velocity with a little noise, and its position (from 40 m ahead of the HV at 100 m)."""
    t = np.arange(n) * DT
    v = lead_speed(G1_LIKE_PROFILES[profile], t) + np.random.default_rng(seed).normal(0, 0.2, n)
    p = 140.0 + np.concatenate([[0.0], np.cumsum(v[:-1]) * DT])
    return v, p


@pytest.mark.parametrize("form", ["lag", "command"])
def test_zero_gain_is_eq1_bit_for_bit(form):
    # k_g = 0: the discrete model is eq. (1)'s ARX and the free run is ARX.simulate, bit for bit
    m = HumanModel(EQ11, Spacing(k_g=0.0, g0=8.0, h=1.4), form)
    d = m.discretise(DT)
    assert d.arx == EQ11.discretise(DT) and d.s == (0.0,) * 4
    v, p = leader()
    vh, ph = d.free_run(v, p, 100.0, DT)
    assert vh.tolist() == EQ11.discretise(DT).simulate(v).tolist()
    # and the identification's residuals are eq. (1)'s output error
    tr = GapTrace(v, p, vh + 0.3 * np.sin(np.arange(len(v))), ph, None)
    r = Batch([tr]).residuals([m], DT, gap_weight=0.0)[:, 0]
    assert r.tolist() == output_error(EQ11, [(v, tr.v_follower)], DT)[0].tolist()


def test_lag_coefficients_are_the_continuous_lag_sampled():
    # The spacing input's coefficients: the ZOH-sampled k_g e^{-Td s}/den (Pade), against scipy's continuous simulation
    d = SPACED.discretise(DT)
    n = 400
    e = np.random.default_rng(3).normal(0, 5, n)           # held over each sample (ZOH)
    y = np.zeros(n)
    for k in range(n):
        past = [y[k - i] if k >= i else 0.0 for i in range(1, 5)]
        ep = [e[k - i] if k >= i else 0.0 for i in range(1, 5)]
        y[k] = recursion(d.arx.c, (0.0,) * 4, past, (0.0,) * 4, d.s, ep)
    tf = SPACED.tf
    lag = HumanTF(K=SPACED.spacing.k_g, Tz=0.0, gamma=tf.gamma, Tw=tf.Tw, Td=tf.Td).continuous(2)
    sys = scipy.signal.lti(np.squeeze(lag.num[0][0]), np.squeeze(lag.den[0][0]))
    _, ref, _ = scipy.signal.lsim(sys, e, np.arange(n) * DT, interp=False)
    np.testing.assert_allclose(y, ref, atol=1e-9)


@pytest.mark.parametrize("form", ["lag", "command"])
def test_free_run_equals_the_closed_loop_filter(form):
    # Second implementation: the closed loop as one rational filter.  With D = 1 - q^-1 and the
    # trapezoid D p_H = T/2 (1 + q^-1) v_H:  [D A + T/2 (1 + q^-1) S + h D S] v = D B v_L + D S x,
    # x_k = p_L(k) - p_H(0) - g0 (k >= 0)
    m = HumanModel(SPACED.tf, SPACED.spacing, form)
    d = m.discretise(DT)
    v, p = leader(2, seed=4)
    vh, ph = d.free_run(v, p, 100.0, DT)
    A, B, S = np.r_[1.0, d.arx.c], np.r_[0.0, d.arx.b], np.r_[0.0, d.s]
    D = np.array([1.0, -1.0])
    den = np.convolve(D, A) + 0.5 * DT * np.convolve([1.0, 1.0], S) + d.h * np.convolve(D, S)
    x = p - 100.0 - d.g0
    ref = scipy.signal.lfilter(np.convolve(D, B), den, v) + scipy.signal.lfilter(np.convolve(D, S), den, x)
    np.testing.assert_allclose(vh, ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ph, 100.0 + np.concatenate([[0.0], np.cumsum(0.5 * (vh[1:] + vh[:-1])) * DT]), atol=1e-8)


def python_free_run(d, v, p, p0):
    """The spacing model's free run as a plain Python loop over the samples (the reference of the compiled one)."""
    vh, ph, hist, lead, err, pos = [], [], [0.0] * 4, [0.0] * 4, [0.0] * 4, p0
    for k in range(len(v)):
        y = recursion(d.arx.c, d.arx.b, hist, lead, d.s, err)
        if k:
            pos = pos + 0.5 * DT * (hist[0] + y)
        vh.append(y)
        ph.append(pos)
        hist, lead = [y] + hist[:3], [v[k]] + lead[:3]
        err = [(p[k] - pos) - d.g0 - d.h * y] + err[:3]
    return np.array(vh), np.array(ph)


def test_batched_free_runs_are_each_runs_python_loop_bit_for_bit():
    # Batch.simulate: runs of different lengths x models side by side in one compiled call; each (run, model)
    # equals the plain Python loop of that model on that run alone, to the last bit
    models = [HumanModel(HumanTF(K=1.0, Tz=2.5 + i, gamma=1.2, Tw=1.8, Td=0.9), Spacing(k_g=0.1 * i, g0=6.0, h=1.5))
              for i in range(3)]
    traces = []
    for j, n in enumerate((600, 450, 600)):
        v, p = leader(j % 2 + 1, n=n, seed=j)
        traces.append(GapTrace(v, p, v, p - 40.0 - j, None))
    vh, ph = Batch(traces).simulate(models, DT)
    for i, m in enumerate(models):
        d = m.discretise(DT)
        for j, tr in enumerate(traces):
            ref_v, ref_p = python_free_run(d, tr.v_leader, tr.p_leader, tr.p_follower[0])
            n = len(tr.v_leader)
            assert vh[:n, j, i].tolist() == ref_v.tolist() and ph[:n, j, i].tolist() == ref_p.tolist()


def test_the_spacing_model_holds_the_gap_the_velocity_model_loses():
    # Steady state: a gap-keeping driver settles at g0 + h v behind a constant-speed leader; eq. (1) with K < 1 drifts
    v = np.full(3000, 15.0)
    p = 140.0 + np.arange(3000) * DT * 15.0
    vh, ph = SPACED.discretise(DT).free_run(v, p, 100.0, DT)
    assert p[-1] - ph[-1] == pytest.approx(6.0 + 1.5 * 15.0, abs=0.05)
    assert vh[-1] == pytest.approx(15.0, abs=1e-3)


def test_identification_recovers_known_gains():
    # Runs made by a known spacing model (plus sensor noise): the fit finds its gains
    rng = np.random.default_rng(7)
    traces = []
    for prof, seed in ((1, 1), (2, 2), (3, 3)):
        v, p = leader(prof, n=1500, seed=seed)
        vh, ph = SPACED.discretise(DT).free_run(v, p, 100.0, DT)
        traces.append(GapTrace(v, p, vh + rng.normal(0, 0.05, len(v)), ph, None))
    start = {**paper.EQ11, "K": 1.0, "k_g": 0.05, "g0": 15.0, "h": 0.8}
    bounds = {"K": (0.5, 1.5), "Tz": (0, 15), "gamma": (0.2, 4), "Tw": (0.3, 10), "Td": (0.05, 2),
              "k_g": (-0.5, 2), "g0": (0, 60), "h": (0, 4)}
    f = fit_spacing(traces, DT, bounds, start, gap_weight=0.05, n_starts=1, fixed={"K": 1.0})
    got = f.model.to_dict()
    for name, want in SPACED.spacing.to_dict().items():
        assert got[name] == pytest.approx(want, rel=0.02, abs=0.02), name
    assert max(s["gap_rmse"] for s in scores(f.model, traces, DT)) < 0.2


def _stage_workspace(tmp_path, positions):
    """A workspace for the ``identify_spacing`` stage: two drivers of a known spacing model, in two datasets.

    ``positions[dataset]`` False blanks that dataset's positions (a log without them).
    """
    import json

    import pandas as pd
    import yaml
    from helpers import REPO

    rows = []
    for i, (driver, source, prof, split) in enumerate([("AA", "a.mat", 1, "train"), ("AA", "a.mat", 2, "test"),
                                                       ("BB", "b.mat", 1, "train"), ("BB", "b.mat", 3, "train")]):
        v, p = leader(prof, n=900, seed=i)
        vh, ph = SPACED.discretise(DT).free_run(v, p, 100.0, DT)
        f = pd.DataFrame({"run_id": f"logdata{prof}_{driver}", "driver": driver, "source": source, "split": split,
                          "time": np.arange(len(v)) * DT, "v_leader": v, "p_leader": p, "v_follower": vh,
                          "p_follower": ph, "valid": True})
        if not positions[source]:
            f[["p_leader", "p_follower"]] = np.nan
        rows.append(f)
    (tmp_path / "data_processed").mkdir()
    pd.concat(rows, ignore_index=True).to_parquet(tmp_path / "data_processed" / "runs.parquet")
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "transfer_function.json").write_text(json.dumps({"fitted": paper.EQ11}))
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["identify_spacing"].update(workers=1, n_starts=1)
    params["identify_spacing"]["bootstrap"].update(resamples=3)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    return tmp_path


@pytest.mark.parametrize("positions", [{"a.mat": True, "b.mat": False}, {"a.mat": False, "b.mat": False}])
def test_a_dataset_without_positions_keeps_the_velocity_only_model(tmp_path, positions, caplog):
    import json

    from helpers import run_cli

    work = _stage_workspace(tmp_path, positions)
    res = run_cli(work, "identify_spacing")
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    warned = [r.getMessage() for r in caplog.records if "no positions" in r.getMessage()]
    assert len(warned) == sum(not v for v in positions.values())
    assert sorted(line.split(": ")[1] for line in warned) == sorted(k for k, v in positions.items() if not v)
    assert all("\n" not in line for line in warned)
    metrics = json.loads((work / "reports" / "metrics" / "spacing.json").read_text())
    assert sorted(metrics["velocity_only"]) == sorted(k for k, v in positions.items() if not v)
    if all(not v for v in positions.values()):
        assert metrics["fitted"] is False
        return
    pooled = metrics["pooled"]["model"]
    assert all(np.isfinite(list(pooled.values())))
    assert pooled["k_g"] == pytest.approx(SPACED.spacing.k_g, rel=0.05)   # dataset a alone still shows the gain
    assert list(metrics["drivers"]) == ["AA"]


@pytest.mark.slow
def test_identification_recovers_the_simulators_gains_within_their_intervals():
    # Runs made by the driver simulator (per-run eq. (1) draws, distraction, disturbance, sensor noise) for two
    # drivers of known spacing response: each driver's bootstrap interval holds its k_g, g0 and h
    import pandas as pd
    import yaml
    from helpers import REPO

    from pipeline.commands.make_default_data import driver_model
    from pipeline.hv.simulator import simulate_run
    from pipeline.study.spacing import SpacingSettings, fit_all

    params = yaml.safe_load((REPO / "params.yaml").read_text())
    model = driver_model(params["simulator"])
    truth = {"AA": Spacing(k_g=0.2, g0=10.0, h=1.4), "BB": Spacing(k_g=0.25, g0=18.0, h=0.9)}
    rows, t = [], np.arange(0, 180.0, DT)
    for d, sp in truth.items():
        for i, prof in enumerate((1, 2, 3)):
            log, _ = simulate_run(G1_LIKE_PROFILES[prof], model, np.random.default_rng([7, i, len(d) + ord(d[0])]),
                                  spacing=sp)
            col = {name: np.interp(t, log[:, 0], log[:, j]) for name, j in
                   (("v_leader", 4), ("p_leader", 6), ("v_follower", 7), ("p_follower", 9))}
            rows.append(pd.DataFrame({"run_id": f"logdata{prof}_{d}", "driver": d, "source": "sim.mat",
                                      "split": "train" if i < 2 else "test", **col, "valid": True}))
    params["identify_spacing"]["bootstrap"]["resamples"] = 10
    fits = fit_all(pd.concat(rows, ignore_index=True), SpacingSettings.from_params(params))
    for d, sp in truth.items():
        iv = fits["drivers"][d]["interval"]
        for name, want in sp.to_dict().items():
            assert iv[name][0] <= want <= iv[name][1], (d, name, want, iv[name])
    assert fits["pooled"]["interval"]["k_g"][0] > 0


def _drive_plant(spacing, steps=1500, accel=None):
    """A plant of two AVs and an HV (no GP) stepped with given AV accelerations; HV velocities and gaps."""
    from pipeline.mpc.plant import Plant

    plant = Plant(EQ11.discretise(DT), None, DT, p_av=[0.0, -20.0], p_h=-40.0, v_av=[15.0, 15.0], spacing=spacing)
    rng = np.random.default_rng(11)
    acc = rng.normal(0.0, 0.5, (steps, 2)) if accel is None else accel
    v, gap = [], []
    for k in range(steps):
        plant.step(acc[k][None, :])
        v.append(plant.vh_actual[0])
        gap.append(plant.p_av[0, -1] - plant.p_h[0])
    return np.array(v), np.array(gap)


def test_plant_with_zero_spacing_input_is_eq13_bit_for_bit():
    from types import SimpleNamespace

    v0, g0 = _drive_plant(None)
    v1, g1 = _drive_plant(SimpleNamespace(s=np.zeros(4), g0=7.0, h=1.3))
    assert v0.tolist() == v1.tolist() and g0.tolist() == g1.tolist()


def test_plant_human_who_answers_the_gap_settles_at_g0_plus_h_v():
    # AVs at a constant 15 m/s: the velocity-only HV (eq. 11, K = 1) keeps whatever gap its transient left;
    # the gap-answering HV settles at g0 + h v whatever the start
    d = HumanModel(EQ11, Spacing(k_g=0.2, g0=7.0, h=1.3)).discretise(DT)
    still = np.zeros((6000, 2))
    v, gap = _drive_plant(d, steps=6000, accel=still)
    assert gap[-1] == pytest.approx(7.0 + 1.3 * 15.0, abs=0.05) and v[-1] == pytest.approx(15.0, abs=1e-3)
    _, gap_vo = _drive_plant(None, steps=6000, accel=still)
    assert abs(gap_vo[-1] - (7.0 + 1.3 * 15.0)) > 5.0


def test_gp_data_of_the_spacing_model_with_zero_gain_is_eq10_bit_for_bit():
    import pandas as pd

    from pipeline.gp.discrepancy import discrepancy_frame

    rows = []
    for i, prof in enumerate((1, 2)):
        v, p = leader(prof, n=600 - 150 * i, seed=i)   # two lengths: the runs are simulated side by side, padded
        vh = EQ11.discretise(DT).simulate(v) + np.random.default_rng(i).normal(0, 0.3, len(v))
        rows.append(pd.DataFrame({"run_id": f"r{i}", "split": "train", "time": np.arange(len(v)) * DT, "v_leader": v,
                                  "p_leader": p, "v_follower": vh, "p_follower": 100.0 + np.cumsum(vh) * DT,
                                  "valid": True}))
    table = pd.concat(rows, ignore_index=True)
    d = HumanModel(EQ11, Spacing(k_g=0.0, g0=5.0, h=1.0)).discretise(DT)
    ref = discrepancy_frame(table, d.arx, subsample=5)

    def runs_of(model):
        return lambda groups: model.free_runs([(g.v_leader.to_numpy(), g.p_leader.to_numpy(),
                                                float(g.p_follower.iloc[0])) for g in groups], DT)

    got = discrepancy_frame(table, d.arx, subsample=5, free_run=runs_of(d))
    pd.testing.assert_frame_equal(got, ref, check_exact=True)
    # with a gain, the discrepancy is that of the spacing model's own free run (the gap it simulates)
    d2 = SPACED.discretise(DT)
    got2 = discrepancy_frame(table, d2.arx, subsample=5, free_run=runs_of(d2))
    for run_id, run in table.groupby("run_id"):   # each run's own free run, alone: the same floats
        v2, _ = d2.free_run(run.v_leader.to_numpy(), run.p_leader.to_numpy(), 100.0 + run.v_follower.iloc[0] * DT, DT)
        np.testing.assert_array_equal(got2[got2.run_id == run_id].v_arx.to_numpy(), v2[1:])
