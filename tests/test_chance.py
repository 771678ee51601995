"""The chance constraint for correlated deviations, the residual model, the controller's own ARX filter, calibration."""

import numpy as np
import pytest
from scipy.stats import norm

from pipeline.gp.residuals import ar1
from pipeline.mpc import chance
from pipeline.mpc.engine import make_controller, run, run_one
from pipeline.mpc.loop_metrics import calibration
from pipeline.mpc.plant import Plant, initial_positions
from pipeline.mpc.nlp import Controller
from pipeline.mpc.observer import ARXObserver
from pipeline.mpc.settings import Settings
from helpers import ARX, CONTROL_TOL, make_exact_gp
from helpers import make_gp


def closed_form(n, rho):
    """Var of the sum of n consecutive values of a unit stationary AR(1) process."""
    if rho == 0.0:
        return float(n)
    return n * (1 + rho) / (1 - rho) - 2 * rho * (1 - rho**n) / (1 - rho) ** 2


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9, 0.987])
def test_correlated_position_variance_against_the_closed_form(rho):
    T, N = 0.1, 10
    var, shift = chance.position_moments(np.ones(N), T, rho)
    np.testing.assert_allclose(var, [T * T * closed_form(i + 1, rho) for i in range(N)], rtol=1e-12)
    assert not shift.any()
    if rho == 0.0:   # eq. (15d): the sum of the stage variances
        s = np.random.default_rng(0).uniform(0.2, 2.0, N)
        np.testing.assert_allclose(chance.position_moments(s, T, 0.0)[0], T * T * np.cumsum(s * s), rtol=1e-12)


def test_conditional_moments_against_a_simulated_ar1():
    # given z_0, the sum of z_0..z_{i}: mean z_0 sum rho^j, variance of the innovations' sum
    rho, T, N, z0 = 0.9, 0.1, 6, 1.3
    s = np.array([1.0, 0.8, 1.2, 1.1, 0.9, 1.0])
    rng = np.random.default_rng(1)
    M = 200_000
    z = np.empty((M, N))
    z[:, 0] = z0
    for j in range(1, N):
        z[:, j] = rho * z[:, j - 1] + np.sqrt(1 - rho**2) * rng.standard_normal(M)
    pos = T * np.cumsum(s * z, axis=1)
    var, shift = chance.position_moments(s, T, rho, conditional=True, z_now=z0)
    np.testing.assert_allclose(shift, pos.mean(axis=0), atol=4 * T * 0.01)
    np.testing.assert_allclose(var, pos.var(axis=0), rtol=0.02, atol=1e-12)
    assert var[0] == 0.0                      # the measured stage is known
    # the measured start: stage 0 is not uncertain either way
    v1, s1 = chance.position_moments(s, T, rho, conditional=True, z_now=z0, first=1)
    assert v1[0] == 0.0 and s1[0] == 0.0


@pytest.mark.parametrize("rho, N", [(0.5, 10), (0.9, 10), (0.984, 10), (0.984, 3)])
def test_tail_closure_is_the_conditional_mean_of_the_positions_after_the_horizon(rho, N):
    # E[sum_{j >= N} T s z_j | z_0] for a unit AR(1): the explicit (long) sum of T s z_0 rho^j
    T, s, z0 = 0.1, 0.9, np.array([1.7, -0.4])
    explicit = T * s * z0 * sum(rho**j for j in range(N, 20_000))
    np.testing.assert_allclose(chance.tail_closure(s, T, rho, N, z0), explicit, rtol=1e-10)


def test_residual_tail_moves_only_the_last_stages_margin():
    var_d, z = np.full((2, 10), 0.7), np.array([2.0, -1.0])
    base = Settings(residual_rho=0.98, residual_measured=True, deviation_noise=True)
    tail = Settings(residual_rho=0.98, residual_measured=True, deviation_noise=True, residual_tail=True)
    (m0, s0), (m1, s1) = chance.margins(var_d, 0.2, base, z), chance.margins(var_d, 0.2, tail, z)
    np.testing.assert_array_equal(s0, s1)          # the prediction's mean is the same
    np.testing.assert_array_equal(m0[:, :-1], m1[:, :-1])
    np.testing.assert_allclose(m1[:, -1] - m0[:, -1], 0.1 * np.sqrt(0.9) * z * 0.98**10 / 0.02, rtol=1e-12)
    with pytest.raises(ValueError, match="residual_tail"):
        Settings(residual_rho=0.98, residual_tail=True)


@pytest.mark.parametrize("kw", [
    {"residual_rho": 0.0, "deviation_noise": True},
    {"residual_rho": 0.97},
    {"residual_rho": 0.97, "residual_measured": True, "deviation_noise": True, "delta": 0.0},
    {"residual_rho": 0.984, "residual_measured": True, "deviation_noise": True, "residual_tail": True},
    {"residual_rho": 0.984, "residual_measured": True, "residual_tail": True, "delta": 0.0},
    {"residual_rho": 0.9, "residual_measured": True, "prediction_start": "measured", "residual_tail": True,
     "delta_ext": 1.5, "N": 7},
])
def test_compiled_margins_equal_the_reference_bit_for_bit(kw):
    # the QP engine's compiled margins against position_moments (numpy), at random variances and deviations
    # (delta 0: the margin is then the variance's square root alone, which a rounding difference would show in)
    s = Settings(**kw)
    rng = np.random.default_rng(3)
    var_d = rng.uniform(0.0, 3.0, (5, s.N))
    var_d[0, :] = 0.0                           # a plan on the support points: no latent variance
    z = rng.normal(0.0, 2.0, 5) if s.residual_measured else None
    z_p = float(norm.ppf(s.p_def))
    fast = chance.Margins(s, z_p)(var_d, 0.37, z)
    reference = chance.margins(var_d, 0.37, s, z, z_p)
    for a, b in zip(fast, reference):
        assert a.shape == b.shape and np.array_equal(a, b)
    if s.residual_measured:
        with pytest.raises(ValueError, match="z_now"):
            chance.Margins(s, z_p)(var_d, 0.37)


@pytest.mark.parametrize("rho", [0.5, 0.9, 0.98])
def test_residual_model_recovers_rho_within_its_interval(rho):
    rng = np.random.default_rng(int(rho * 100))
    runs = []
    for _ in range(6):                       # six runs of 1800 samples, as the default data's train runs
        z = [rng.standard_normal()]
        for e in rng.standard_normal(1799):
            z.append(rho * z[-1] + np.sqrt(1 - rho**2) * e)
        runs.append(np.array(z))
    fit = ar1(runs)
    assert fit["ci_low"] <= rho <= fit["ci_high"]
    assert fit["ci_high"] - fit["ci_low"] < 0.05
    assert fit["innovation_variance"] == pytest.approx(1 - rho**2, rel=0.15)


def test_independent_settings_leave_the_gp_mpc_bit_for_bit():
    gp = make_gp()
    p_av, p_h = initial_positions(2, 20.0)
    runs = [run_one(make_controller("gp", s, arx=ARX, gp=gp), Plant(ARX, gp, 0.1, p_av, p_h), [[0.0, 20.0], [3.0, 10.0]],
                    6.0, 0.1, 10)["acc"] for s in (Settings(), Settings(residual_rho=0.0, residual_measured=False))]
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize("kw", [dict(residual_rho=0.9, residual_measured=True, deviation_noise=True),
                                dict(residual_rho=0.5), dict(prediction_start="measured"),
                                dict(prediction_start="measured", residual_rho=0.9, residual_measured=True),
                                dict(residual_rho=0.95, residual_measured=True, deviation_noise=True, residual_tail=True)])
def test_qp_equals_ipopt_for_the_correlated_chance_constraint(kw):
    gp = make_gp()
    s = Settings(**kw)
    p_av, p_h = initial_positions(2, 20.0)
    rng = [np.random.default_rng(3)]
    rec = run(make_controller("gp", s, arx=ARX, gp=gp), Plant(ARX, gp, 0.1, p_av, p_h, rngs=rng, correlation=0.9),
              [[0.0, 20.0], [3.0, 10.0]], 8.0, 0.1, s.N, keep_measurements=True)
    ipopt = Controller("gp", Settings(solver="ipopt", **kw), arx=ARX, gp=gp)
    for k, (m, plan, ch) in enumerate(zip(rec["measurements"], rec["plans"], rec["chances"])):
        x, ok = ipopt.solve_from(m.row(0), plan[0], None, None if ch is None else (ch[0][0], ch[1][0]))
        assert ok
        assert np.max(np.abs(x[[0, 10]] - rec["acc"][0, k])) <= CONTROL_TOL


def test_the_controllers_arx_filter_is_the_plants_own_state():
    plant = Plant(ARX, make_exact_gp(), 0.1, [0.0, -20.0], -40.0)
    obs = ARXObserver(ARX)
    rng = np.random.default_rng(4)
    for _ in range(60):
        m = plant.measure(np.zeros(10))
        np.testing.assert_array_equal(obs.update(m.vl_hist), plant.vh_hist)
        plant.step(rng.uniform(-1, 3, 2))


def test_calibration_of_a_controller_that_knows_its_plant():
    # the plant draws exactly the deviation the controller models: the realised positions beyond the chance
    # constraint's bound are 1 - p_def of the predictions (binomial test), with and without correlation
    gp = make_exact_gp()
    z = norm.ppf(0.95)
    for rho, kw in ((0.0, dict(deviation_noise=True)),
                    (0.9, dict(residual_rho=0.9, residual_measured=True, deviation_noise=True))):
        rngs = [np.random.default_rng(np.random.SeedSequence([11, i])) for i in range(12)]
        rec = run(make_controller("gp", Settings(**kw), arx=ARX, gp=gp),
                  Plant(ARX, gp, 0.1, [0.0, -20.0], -40.0, rngs=rngs, correlation=rho), [[0.0, 20.0]], 20.0, 0.1, 10,
                  keep_predictions=True)
        c = calibration(rec, z, 30)
        i = 4                                    # the fifth stage, 0.5 s ahead
        n, beyond = int(c[0, i]), int(c[2, i])
        assert abs(beyond / n - 0.05) < 0.02, (rho, beyond / n)
