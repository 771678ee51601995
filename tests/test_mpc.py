"""MPC: closed-form CasADi GP, one ARX recursion, the chance-constraint margin, closed loops."""

import casadi as ca
import numpy as np
import pytest

from pipeline.mpc.engine import make_controller, run_one
from pipeline.mpc.formulation import parameters
from pipeline.mpc.loop_metrics import metrics
from pipeline.mpc.plant import Plant, initial_positions
from pipeline.mpc.nlp import Controller
from pipeline.mpc.gp_casadi import gp_mean, gp_variance
from pipeline.mpc.settings import Settings, tightening
from helpers import ARX, make_gp


def test_casadi_gp_equals_numpy_predict():
    gp = make_gp()
    a = ca.SX.sym("a", 2)
    f = ca.Function("f", [a], [gp_mean(gp, a), gp_variance(gp, a)])
    pts = np.random.default_rng(1).uniform(-5, 35, (50, 2))
    mean, var = gp.predict(pts)
    for i, p in enumerate(pts):
        m, v = f(p)
        assert float(m) == pytest.approx(mean[i], abs=1e-9)
        assert float(v) == pytest.approx(var[i], abs=1e-9)


def test_mpc_prediction_uses_the_plant_arx():
    # The controller's HV velocity prediction (21d) equals the plant's ARX (eq. 13 with no GP) under the same controls.
    s = Settings(solver="ipopt")
    ctrl = Controller("nominal", s, arx=ARX)
    p_av, p_h = initial_positions(2, 20.0)
    plant = Plant(arx=ARX, gp=None, T=0.1, p_av=p_av, p_h=p_h)
    rng = np.random.default_rng(0)
    for _ in range(25):  # some history first
        plant.step(rng.uniform(0, 2, 2))
    m = plant.measure(np.full(s.N, 20.0)).row(0)
    acc = rng.uniform(-1, 1, (s.N, 2))
    x = np.concatenate([acc.T.ravel(), np.zeros(ctrl.nx - acc.size)])
    pred = np.asarray(ctrl.problem.trajectories(x, parameters(m, np.zeros(s.N)))[3]).ravel()
    actual = []
    for i in range(s.N):
        plant.step(acc[i])
        actual.append(plant.vh_hist[0, 0])
    np.testing.assert_allclose(pred, actual, atol=1e-10)


def test_tightening_grows_with_variance_and_vanishes_for_nominal():
    v = np.array([0.0, 0.1, 0.5, 1.0, 4.0])
    t = tightening(0.95, v)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(1.6448536 * 2.0, rel=1e-6)
    assert tightening(0.5, 4.0) == pytest.approx(0.0, abs=1e-12)
    gp = make_gp()
    p_av, p_h = initial_positions(2, 20.0)
    margins = {}
    for kind in ("nominal", "gp"):
        ctrl = make_controller(kind, Settings(), arx=ARX, gp=gp)
        plant = Plant(arx=ARX, gp=gp, T=0.1, p_av=p_av, p_h=p_h)
        for _ in range(20):
            acc, info = ctrl.solve(plant.measure(np.full(10, 20.0)))
            plant.step(acc)
        margins[kind] = info["margin_1"][0]
    assert margins["nominal"] == pytest.approx(20.0)
    assert margins["gp"] > 20.0


def closed(kind, n_av=2, p_h=None, duration=6.0, segments=((0.0, 20.0),), **kw):
    gp = make_gp()
    s = Settings(n_av=n_av, **kw)
    p_av, ph0 = initial_positions(n_av, 20.0)
    plant = Plant(arx=ARX, gp=gp, T=0.1, p_av=p_av, p_h=ph0 if p_h is None else p_h)
    rec = run_one(make_controller(kind, s, arx=ARX, gp=gp), plant, [list(x) for x in segments], duration, 0.1, s.N)
    return rec, metrics(rec, exclude_start=1.0)


@pytest.mark.parametrize("solver", ["qp", "sqp"])
@pytest.mark.parametrize("kind", ["nominal", "gp", "csm"])
def test_short_closed_loop_keeps_av_gaps(kind, solver):
    rec, m = closed(kind, segments=((0.0, 20.0), (3.0, 10.0)), solver=solver)
    assert m["min_gap_av_av"] >= 20.0 - 1e-4
    assert m["solver_failures"] == 0


@pytest.mark.parametrize("solver", ["qp", "ipopt"])
def test_hv_too_close_still_returns_controls_with_slack(solver):
    rec, m = closed("gp", p_h=-25.0, duration=3.0, solver=solver)   # HV 5 m behind the last AV at -20 m
    assert len(rec["acc"]) == 30 and np.all(np.isfinite(rec["acc"]))
    assert m["slack_max"] > 1.0            # the gap constraint cannot hold at first: slack records by how much
    assert m["solver_failures"] == 0


def test_qp_slack_is_the_casadi_slack():
    # the QP engine has no slack variables (DAQP soft constraints); what it reports is the violation, which is the
    # optimal slack of the CasADi formulation
    rec_q, _ = closed("gp", p_h=-25.0, duration=3.0, solver="qp")
    rec_i, _ = closed("gp", p_h=-25.0, duration=3.0, solver="ipopt")
    np.testing.assert_allclose(rec_q["slack_sum"], rec_i["slack_sum"], atol=1e-5)


def test_three_avs():
    rec, m = closed("gp", n_av=3)
    assert rec["p_av"].shape[1] == 3
    assert m["min_gap_av_av"] >= 20.0 - 1e-4


def test_sqp_matches_ipopt():
    rec_s, m_s = closed("gp", solver="sqp", segments=((0.0, 20.0), (3.0, 10.0)))
    rec_i, m_i = closed("gp", solver="ipopt", segments=((0.0, 20.0), (3.0, 10.0)))
    np.testing.assert_allclose(rec_s["acc"], rec_i["acc"], atol=1e-4)
