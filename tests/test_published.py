"""The published code's conventions: replay of the published run, the change terms, profiles, plant options."""

import hashlib
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import scipy.io

from pipeline.common import config
from pipeline.study import control as study
from pipeline.hv.arx import ARX
from pipeline.mpc.engine import make_controller, run_one
from pipeline.mpc.plant import Plant, PlantOptions, initial_positions
from pipeline.mpc.nlp import Controller
from pipeline.mpc.condense import Problem
from pipeline.mpc.replay import agreement, recorded_measurements, replay
from pipeline.mpc.scenario import reference_speed
from pipeline.mpc.settings import Settings
from pipeline.paper import REFERENCE_SHA256
from helpers import ARX as PAPER_ARX
from helpers import CONTROL_TOL, make_exact_gp
from helpers import make_gp

REPO = Path(__file__).resolve().parents[1]
ARX4 = ARX(c=(-3.0227, 3.3543, -1.6329, 0.3014), b=(0.0063, -0.0303, 0.0495, -0.0254))   # eq. (11), 4 decimals


def reference_file():
    for cand in (REPO / "data_raw" / "reference" / "published_nominal_braking.mat",
                 REPO.parent / "shared" / "reference" / "published_nominal_braking.mat"):
        if cand.is_file():
            return cand
    pytest.skip("published_nominal_braking.mat not found (python -m pipeline fetch-reference, or ../shared/reference/)")


@pytest.fixture(scope="module")
def published():
    path = reference_file()
    assert hashlib.sha256(path.read_bytes()).hexdigest() == REFERENCE_SHA256
    rec = scipy.io.loadmat(path)
    K = rec["av_accel"].shape[0]
    v_ref = np.array([np.full(10, float(reference_speed([[0.0, 20.0], [15.0, 10.0]], 0.1 * k))) for k in range(K)])
    return rec, recorded_measurements(rec["pp0"], rec["vv0"], rec["pp0_h_gp"], rec["vv0_h_gp"], v_ref)


def test_replay_tells_the_published_cost_from_the_printed_one(published):
    rec, ms = published
    params = config.load_params(REPO / "params.yaml")
    pub = study.ClosedLoop.from_params(params).settings(kind="nominal", profile="published_code")
    printed = study.ClosedLoop.from_params(params).settings(kind="nominal", profile="printed")
    _, with_terms = agreement(replay(make_controller("nominal", pub, arx=ARX4), ms), rec["av_accel"])
    _, without = agreement(replay(make_controller("nominal", printed, arx=ARX4), ms), rec["av_accel"])
    assert with_terms["within_tolerance"] >= 270          # an independent re-implementation matched 274
    assert with_terms["median_abs_difference"] < 1e-4
    assert without["within_tolerance"] < 30 and without["median_abs_difference"] > 0.01


def test_recorded_measurements_follow_the_file_layout(published):
    rec, ms = published
    m = ms[7]
    np.testing.assert_array_equal(m.p_av, rec["pp0"][7])
    assert m.vh_hist[0] == rec["vv0_h_gp"][6, 0] and m.vh_hist[4] == rec["vv0_h_gp"][2, 0]
    assert m.vl_hist[0] == rec["vv0"][6, 1] and m.vl_hist[3] == rec["vv0"][3, 1]
    assert ms[0].vh_hist.sum() == 0.0 and ms[2].vh_hist[3] == 0.0 and ms[2].vl_hist[2] == 0.0


def hand_cost(s, v0, vref, acc):
    """(21a) plus the change terms, summed by hand: acc (N, na)."""
    N = len(acc)
    v = [np.asarray(v0, dtype=float)]
    for i in range(N):
        v.append(v[-1] + s.T * acc[i])
    c = sum(s.Q1 * (v[i][0] - vref) ** 2 + s.Q2 * (v[i][1] - v[i][0]) ** 2 for i in range(1, N + 1))
    c += s.R * np.sum(acc**2)
    c += s.vel_change * sum(np.sum((v[i + 1] - v[i]) ** 2) for i in range(N))
    c += s.acc_change * sum(np.sum((acc[i + 1] - acc[i]) ** 2) for i in range(N - 1))
    return c


def test_change_terms_against_a_hand_computed_cost_on_a_two_step_horizon():
    s = Settings(N=2, vel_change=3.0, acc_change=7.0)
    P = Problem("nominal", s, PAPER_ARX)
    rng = np.random.default_rng(5)
    v0, vref = np.array([12.0, 11.0]), 20.0
    m = np.concatenate([v0, [0.0, -20.0], [-40.0], np.zeros(5), np.zeros(4), np.full(2, vref)])
    a1, a2 = rng.uniform(-2, 2, (2, 2)), rng.uniform(-2, 2, (2, 2))      # (N, na)

    def qp_cost(a):
        x = a.T.ravel()
        return 0.5 * x @ P.H @ x + (P.F @ m) @ x

    # the QP's objective equals the hand cost up to a constant: compare differences
    assert qp_cost(a2) - qp_cost(a1) == pytest.approx(hand_cost(s, v0, vref, a2) - hand_cost(s, v0, vref, a1), rel=1e-12)
    # and the CasADi controller's objective (slacks at zero) is the hand cost itself
    ctrl = Controller("nominal", Settings(N=2, vel_change=3.0, acc_change=7.0, solver="ipopt"), arx=PAPER_ARX)
    nlp = ctrl.problem.nlp
    f = ca.Function("f", [nlp["x"], nlp["p"]], [nlp["f"]])
    for a in (a1, a2):
        x = np.concatenate([a.T.ravel(), np.zeros(ctrl.nx - 4)])
        p = np.concatenate([v0, [0.0, -20.0, -40.0], np.zeros(9), np.full(2, vref), np.zeros(5), np.zeros(2), np.zeros(4)])
        assert float(f(x, p)) == pytest.approx(hand_cost(s, v0, vref, a), rel=1e-12)


@pytest.mark.parametrize("kw", [dict(vel_change=5.0, acc_change=10.0), dict(hard_gaps=True), dict(tightening="std")])
def test_qp_equals_ipopt_with_the_published_options(kw):
    gp = make_gp()
    s = Settings(**kw)
    p_av, p_h = initial_positions(2, 20.0)
    kind = "nominal" if kw.get("hard_gaps") else "gp"
    rec = run_one(make_controller(kind, s, arx=PAPER_ARX, gp=gp), Plant(PAPER_ARX, gp, 0.1, p_av, p_h),
                  [[0.0, 20.0], [3.0, 10.0]], 8.0, 0.1, s.N, keep_measurements=True)
    ipopt = Controller(kind, Settings(solver="ipopt", **kw), arx=PAPER_ARX, gp=gp)
    for m, plan, acc in zip(rec["measurements"], rec["plans"], rec["acc"]):
        x, ok = ipopt.solve_from(m, plan)
        assert ok
        assert np.max(np.abs(x[[0, 10]] - acc)) <= CONTROL_TOL


def test_printed_profile_leaves_the_controllers_bit_for_bit():
    params = config.load_params(REPO / "params.yaml")
    gp = make_gp()
    p_av, p_h = initial_positions(2, 20.0)
    base = dict(T=0.1, N=10, Q1=5.0, Q2=5.0, R=10.0, p_def=0.95, delta=20.0)
    for kind in ("nominal", "gp"):
        s = study.ClosedLoop.from_params(params).settings(kind=kind, profile="printed")
        assert (s.vel_change, s.acc_change, s.hard_gaps, s.tightening) == (0.0, 0.0, False, "variance")
        assert study.ClosedLoop.from_params(params).plant_options("printed") == PlantOptions()
        runs = [run_one(make_controller(kind, st, arx=PAPER_ARX, gp=gp), Plant(PAPER_ARX, gp, 0.1, p_av, p_h),
                        [[0.0, 20.0], [3.0, 10.0]], 6.0, 0.1, 10)["acc"] for st in (s, Settings(**base))]
        np.testing.assert_array_equal(runs[0], runs[1])


def test_published_plant_conventions_against_a_hand_simulation():
    gp = make_exact_gp()
    opts = PlantOptions(av_delay=1, gp_input="measured", position_update="new")
    plant = Plant(PAPER_ARX, gp, 0.1, [0.0], -20.0, options=opts)
    rng = np.random.default_rng(0)
    acc = rng.uniform(0, 3, 40)
    # the published script's loop, written out: vA(k+1) from vL(k-1..k-4); v(k+1) = max(vA + mu(v(k), vL(k-1)), 0);
    # p(k+1) = p(k) + T v(k+1)
    vA, v, vL, p, vl_now = [0.0] * 4, [0.0] * 5, [0.0] * 5, -20.0, 0.0
    v[0] = max(0.0, gp.predict([[0.0, 0.0]])[0][0])
    for k in range(40):
        m = plant.measure(np.zeros(10))
        np.testing.assert_allclose(m.vh_hist[0], v, atol=1e-12)      # a sensor measures the actual velocities
        np.testing.assert_allclose(m.p_h[0], p, atol=1e-12)
        vA_next = PAPER_ARX.step(vA, vL[:4])
        vL = [vl_now] + vL[:4]
        v_next = max(0.0, vA_next + gp.predict([[v[0], vL[1]]])[0][0])
        p += 0.1 * v_next
        vA = [vA_next] + vA[:3]
        v = [v_next] + v[:4]
        plant.step([acc[k]])
        vl_now = float(plant.v_av[0, 0])
        assert plant.vh_actual[0] == pytest.approx(v_next, abs=1e-12)
