"""A GP-MPC whose prediction includes the human's spacing response (pipeline/mpc/condense.py, observer.py)."""

import numpy as np
import pytest

from pipeline import paper
from pipeline.hv.spacing import HumanModel, Spacing
from pipeline.hv.tf import HumanTF
from pipeline.mpc.condense import Problem
from pipeline.mpc.engine import make_controller, run
from pipeline.mpc.nlp import Controller
from pipeline.mpc.observer import PredictionStart
from pipeline.mpc.plant import Plant, initial_positions
from pipeline.mpc.settings import Settings
from helpers import CONTROL_TOL, make_gp

T = 0.1
GAP = HumanModel(HumanTF(**paper.EQ11), Spacing(k_g=0.25, g0=8.0, h=1.4)).discretise(T)
BRAKING = [[0.0, 20.0], [3.0, 10.0]]


def _driven_plant(spacing, gp=None, steps=40, seed=0):
    """A gap plant driven by random AV accelerations, and a prediction start that watched it from the first step."""
    p_av, p_h = initial_positions(2, 20.0)
    plant = Plant(spacing.arx, gp, T, p_av, p_h, spacing=spacing)
    start = PredictionStart(spacing.arx, True, spacing)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        start.prepare(plant.measure(np.full(10, 20.0)))
        plant.step(rng.uniform(0.0, 2.5, 2))
    return plant, start, rng


def test_the_condensed_prediction_is_the_plants_gap_response():
    # (21d) with the spacing input, as affine maps of the controls, against the plant that answers the gap (no GP)
    s = Settings()
    plant, start, rng = _driven_plant(GAP)
    m = start.prepare(plant.measure(np.full(s.N, 20.0)))
    np.testing.assert_array_equal(m.vh_hist, np.column_stack([plant.vh_hist]))   # the filter is the plant's state
    P = Problem("nominal", s, GAP.arx, spacing=GAP)
    acc = rng.uniform(-2.0, 2.0, (2, s.N))
    theta = np.concatenate([acc.ravel(), m.vector[0]])
    vh, gap = [], []
    for i in range(s.N):
        plant.step(acc[:, i])
        vh.append(plant.vh_hist[0, 0])
        gap.append(plant.p_av[0, -1] - plant.p_h[0])
    np.testing.assert_allclose(P.vh_rows @ theta, vh, atol=1e-9)
    np.testing.assert_allclose((P.Ax @ acc.ravel() + P.Am @ m.vector[0])[P.hv], gap, atol=1e-9)
    # the velocity-only prediction misses the response: the gap it predicts differs
    P0 = Problem("nominal", s, GAP.arx)
    m0 = m.vector[0][:P0.nm]
    assert np.max(np.abs((P0.Ax @ acc.ravel() + P0.Am @ m0)[P0.hv] - gap)) > 0.01


@pytest.mark.parametrize("kind", ["nominal", "gp"])
def test_zero_spacing_gain_is_the_velocity_only_controller_bit_for_bit(kind):
    gp = make_gp()
    zero = HumanModel(HumanTF(**paper.EQ11), Spacing(k_g=0.0, g0=8.0, h=1.4)).discretise(T)
    s = Settings()
    p_av, p_h = initial_positions(2, 20.0)
    recs = [run(make_controller(kind, s, arx=GAP.arx, gp=gp, spacing=sp),
                Plant(GAP.arx, gp, T, p_av, p_h, spacing=GAP, rngs=[np.random.default_rng(5)], correlation=0.8),
                BRAKING, 8.0, T, s.N) for sp in (None, zero)]
    np.testing.assert_array_equal(recs[0]["acc"], recs[1]["acc"])


@pytest.mark.parametrize("kw", [{}, dict(prediction_start="measured"),
                                dict(residual_rho=0.9, residual_measured=True, deviation_noise=True)])
def test_qp_equals_ipopt_for_the_controller_that_predicts_the_gap_response(kw):
    gp = make_gp()
    s = Settings(**kw)
    p_av, _ = initial_positions(2, 20.0)
    p_h = -33.0                # 13 m behind the last AV: the HV constraint binds, so the spacing response matters
    plant = Plant(GAP.arx, gp, T, p_av, p_h, spacing=GAP, rngs=[np.random.default_rng(3)], correlation=0.9)
    rec = run(make_controller("gp", s, arx=GAP.arx, gp=gp, spacing=GAP), plant, BRAKING, 8.0, T, s.N,
              keep_measurements=True)
    assert rec["fallback"].sum() == 0
    ipopt = Controller("gp", Settings(solver="ipopt", **kw), arx=GAP.arx, gp=gp, spacing=GAP)
    diffs = []
    for k, (m, plan, ch) in enumerate(zip(rec["measurements"], rec["plans"], rec["chances"])):
        x, ok = ipopt.solve_from(m.row(0), plan[0], None, None if ch is None else (ch[0][0], ch[1][0]))
        assert ok
        diffs.append(np.max(np.abs(x[[0, 10]] - rec["acc"][0, k])))
    assert max(diffs) <= CONTROL_TOL
    assert rec["iterations"].max() >= 2        # the linearised GP mean was iterated where the HV row binds
    # the IPOPT controller run in closed loop by itself makes the same decisions
    plant = Plant(GAP.arx, gp, T, p_av, p_h, spacing=GAP, rngs=[np.random.default_rng(3)], correlation=0.9)
    ref = run(Controller("gp", Settings(solver="ipopt", **kw), arx=GAP.arx, gp=gp, spacing=GAP), plant, BRAKING,
              3.0, T, s.N)
    np.testing.assert_allclose(ref["acc"][0], rec["acc"][0, :30], atol=1e-4)
