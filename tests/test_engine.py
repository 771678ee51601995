"""The closed-loop engine: the condensed QP against IPOPT, lockstep against one rollout at a time, the plant GP forms."""

import numpy as np
import pytest

from pipeline.gp.grid import GriddedGP, tabulate
from pipeline.gp.kernels import se_gp
from pipeline.gp.portable import PortableGP
from pipeline.mpc.engine import make_controller, run, run_one
from pipeline.mpc.plant import Plant, PlantOptions, initial_positions
from pipeline.mpc.nlp import Controller
from pipeline.mpc.condense import Problem
from pipeline.mpc.settings import Settings
from helpers import ARX, CONTROL_TOL, GP_AR1, SCENARIOS, make_exact_gp, make_gp, rngs

def recorded_loop(kind, scenario, gp, **kw):
    s = Settings(**kw)
    p_av, p_h = initial_positions(2, 20.0)
    ctrl = make_controller(kind, s, arx=ARX, gp=gp)
    rec = run_one(ctrl, Plant(ARX, gp, 0.1, p_av, p_h), SCENARIOS[scenario], 30.0, 0.1, s.N, keep_measurements=True)
    return ctrl, rec


def ipopt_control_difference(kind, gp, rec):
    """The largest |first controls - IPOPT's| over a recorded loop, IPOPT solving each step from its states and plan."""
    ipopt = Controller(kind, Settings(solver="ipopt"), arx=ARX, gp=gp)
    diffs = []
    for m, plan, acc in zip(rec["measurements"], rec["plans"], rec["acc"]):
        x, ok = ipopt.solve_from(m, plan)
        assert ok
        diffs.append(np.max(np.abs(x[[0, 10]] - acc)))
    return max(diffs)


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
@pytest.mark.parametrize("kind", ["nominal", "gp", "csm"])
def test_qp_controls_equal_ipopt_on_the_recorded_states(kind, scenario):
    gp = make_gp()
    _, rec = recorded_loop(kind, scenario, gp)
    assert ipopt_control_difference(kind, gp, rec) <= CONTROL_TOL
    assert rec["fallback"].sum() == 0
    if kind == "gp" and scenario == "braking":
        # the HV constraint binds on part of the run, so the linearisation was iterated there
        assert rec["iterations"].max() >= 2


def test_qp_fallback_gives_the_ipopt_answer():
    # at most two QPs and an unreachable tolerance: every step that needs iterating falls back to IPOPT
    gp = make_gp()
    _, rec = recorded_loop("gp", "braking", gp, qp_max_iter=2, qp_tol=1e-30)
    assert rec["fallback"].sum() > 0
    _, ref = recorded_loop("gp", "braking", gp)
    np.testing.assert_allclose(rec["acc"], ref["acc"], atol=CONTROL_TOL)


def test_real_time_iteration_solves_one_qp_per_step():
    gp = make_gp()
    _, rec = recorded_loop("gp", "braking", gp, qp_max_iter=1)
    assert np.all(rec["iterations"] == 1) and rec["fallback"].sum() == 0
    _, ref = recorded_loop("gp", "braking", gp)
    # one linearisation at the shifted plan: close to the converged controls, not equal to them
    diff = np.abs(rec["acc"] - ref["acc"]).max()
    assert 0.0 < diff < 0.5


def test_condensed_prediction_and_cost_equal_the_recursions():
    # the affine maps of Problem against an independent forward simulation of the AVs and the ARX
    s = Settings()
    P = Problem("nominal", s, ARX)
    rng = np.random.default_rng(0)
    v0, p0, ph0 = rng.uniform(5, 25, 2), np.array([0.0, -21.0]), -45.0
    vh_hist, vl_hist, vref = rng.uniform(5, 25, 5), rng.uniform(5, 25, 4), np.full(s.N, 20.0)
    acc = rng.uniform(-2, 2, (2, s.N))
    m = np.concatenate([v0, p0, [ph0], vh_hist, vl_hist, vref])
    theta = np.concatenate([acc.ravel(), m])
    v, p, vh, mu = [v0.copy()], [p0.copy()], list(vh_hist[::-1]), [ph0]
    vl = list(vl_hist[::-1]) + [v0[1]]
    for i in range(s.N):
        p.append(p[-1] + 0.1 * v[-1])
        v.append(v[-1] + 0.1 * acc[:, i])
        mu.append(mu[-1] + 0.1 * vh[-1])
        vh.append(ARX.step(vh[::-1][:4], vl[::-1][:4]))
        vl.append(v[-1][1])
    np.testing.assert_allclose(P.vh_rows @ theta, vh[5:], atol=1e-9)
    gaps = (P.Ax @ acc.ravel() + P.Am @ m)[P.hv]
    np.testing.assert_allclose(gaps, [p[i][1] - mu[i] for i in range(1, s.N + 1)], atol=1e-9)
    cost = sum(s.Q1 * (v[i][0] - 20.0) ** 2 + s.Q2 * (v[i][1] - v[i][0]) ** 2 for i in range(1, s.N + 1)) \
        + s.R * np.sum(acc**2)
    x = acc.ravel()
    quad = 0.5 * x @ P.H @ x + (P.F @ m) @ x
    # equal up to the constant terms of the cost: compare differences between two control sequences
    x2 = x + rng.uniform(-1, 1, x.size)
    v2 = [v0.copy()]
    for i in range(s.N):
        v2.append(v2[-1] + 0.1 * x2.reshape(2, s.N)[:, i])
    cost2 = sum(s.Q1 * (v2[i][0] - 20.0) ** 2 + s.Q2 * (v2[i][1] - v2[i][0]) ** 2 for i in range(1, s.N + 1)) \
        + s.R * np.sum(x2**2)
    quad2 = 0.5 * x2 @ P.H @ x2 + (P.F @ m) @ x2
    assert quad2 - quad == pytest.approx(cost2 - cost, rel=1e-10)


def test_compiled_gp_kernel_against_the_numpy_gp_and_finite_differences():
    gp = make_gp()
    a = np.random.default_rng(2).uniform(0, 30, (20, 2))
    Zs, w = gp.Z / gp.lengthscale, gp.outputscale * gp.w
    mean, grad, hess, var = se_gp(a / gp.lengthscale, Zs, w, gp.mean_constant, gp.outputscale**2 * gp.A,
                                  gp.outputscale + gp.jitter, True)
    m_ref, v_ref = gp.predict(a)
    np.testing.assert_allclose(mean, m_ref, atol=1e-12)
    np.testing.assert_allclose(var, v_ref, atol=1e-12)
    h = 1e-5
    for d in range(2):
        e = np.zeros(2)
        e[d] = h
        fd = (gp.mean(a + e) - gp.mean(a - e)) / (2 * h)
        np.testing.assert_allclose(grad[:, d] / gp.lengthscale[d], fd, atol=1e-7)   # grad is d/d(a / l)
        for c in range(2):
            f = np.zeros(2)
            f[c] = h
            fd2 = (gp.mean(a + e + f) - gp.mean(a + e - f) - gp.mean(a - e + f) + gp.mean(a - e - f)) / (4 * h * h)
            np.testing.assert_allclose(hess[:, d, c] / (gp.lengthscale[d] * gp.lengthscale[c]), fd2, atol=1e-4)


@pytest.mark.parametrize("kind, extra", [("nominal", {}), ("gp", {}), ("csm", {}), ("gp", GP_AR1)],
                         ids=["nominal", "gp", "csm", "gp_ar1"])
def test_lockstep_rollouts_equal_one_at_a_time_bit_for_bit(kind, extra):
    ctrl_gp, plant_gp = make_gp(), tabulate(make_exact_gp(), spacing=0.5)[0]
    s = Settings(**extra)
    ctrl = make_controller(kind, s, arx=ARX, gp=ctrl_gp)
    p_av, p_h = initial_positions(2, 20.0)
    n = 12 if extra else 5
    batch = run(ctrl, Plant(ARX, plant_gp, 0.1, p_av, p_h, rngs=rngs(range(n)), correlation=0.9),
                SCENARIOS["braking"], 20.0, 0.1, s.N)
    for i in ((0, 3) if not extra else range(n)):
        alone = run(ctrl, Plant(ARX, plant_gp, 0.1, p_av, p_h, rngs=rngs([i]), correlation=0.9),
                    SCENARIOS["braking"], 20.0, 0.1, s.N)
        for key in ("acc", "p_av", "ph", "vh", "slack_sum", "iterations"):
            np.testing.assert_array_equal(alone[key][0], batch[key][i], err_msg=f"{kind} rollout {i} {key}")
    assert not np.array_equal(batch["ph"][0], batch["ph"][1])


def test_speed_limit_clamps_the_actual_hv_velocity_and_nothing_else():
    """An HV bounded at v_max drives min(v_max, the unbounded HV's velocity), step by step, on the same draws."""
    gp, T, v_max = make_exact_gp(), 0.1, 24.0
    plants = [Plant(ARX, gp, T, [40.0, 20.0], 0.0, rngs=rngs(range(3), seed=5), correlation=0.98,
                    options=PlantOptions(v_max=limit)) for limit in (np.inf, v_max)]
    free, bounded = plants
    acc = np.column_stack([np.full(3, 1.5), np.full(3, 1.5)])
    p_h, clamped = bounded.p_h.copy(), 0
    for k in range(300):                          # the AVs accelerate to 45 m/s: the HV follows beyond v_max
        v_free = free.vh_actual
        np.testing.assert_array_equal(bounded.vh_actual, np.minimum(v_free, v_max))
        np.testing.assert_array_equal(bounded.vh_hist, free.vh_hist)       # the ARX never sees the clamp
        np.testing.assert_allclose(bounded.p_h, p_h, rtol=0, atol=1e-9)
        p_h = p_h + T * np.minimum(v_free, v_max)
        clamped += int((v_free > v_max).sum())
        for plant in plants:
            plant.step(acc)
    assert clamped > 100 and free.vh_actual.max() > v_max + 5.0
    with pytest.raises(ValueError, match="v_max"):
        PlantOptions(v_max=0.0)


def test_a_deterministic_plant_without_its_variance_runs_the_same_loop_bit_for_bit():
    # variance=False (mpc_profiles, which never reads it) skips the exact GP's quadratic form: the closed loop,
    # which uses the GP's mean only, is the same to the last bit; the variance is then NaN, not a number
    s = Settings()
    p_av, p_h = initial_positions(2, 20.0)
    out = [run_one(make_controller("gp", s, arx=ARX, gp=make_gp()),
                   Plant(ARX, make_exact_gp(), 0.1, p_av, p_h, variance=variance), SCENARIOS["braking"], 20.0, 0.1, s.N)
           for variance in (True, False)]
    for key in ("acc", "p_av", "ph", "vh", "v_av"):
        np.testing.assert_array_equal(out[0][key], out[1][key], err_msg=key)
    assert np.isfinite(out[0]["var"]).all() and out[0]["var"].max() > 0 and np.isnan(out[1]["var"]).all()


def test_batched_plant_gp_equals_the_per_state_gp():
    exact = make_exact_gp()
    grid = tabulate(exact, spacing=0.5)[0]
    a = np.random.default_rng(3).uniform(-5, 40, (64, 2))
    for gp, tol in ((grid, 0.0), (exact, 1e-12)):       # the triangular solve's blocking may move the last bits
        mean, var = gp.predict(a)
        for i in range(len(a)):
            m1, v1 = gp.predict(a[i:i + 1])
            assert abs(m1[0] - mean[i]) <= tol and abs(v1[0] - var[i]) <= tol


def test_grid_variance_from_the_low_rank_factors_equals_a_solve_per_point(monkeypatch):
    """A driver-like plant GP (support along a speed trace, a short lengthscale): the table's variance through the
    factors' low-rank forms is the solve per grid point's (``chunk`` forces that path) to 1e-12, and the mean is
    the same array; with the low-rank arrays over ``SEPARABLE_BYTES`` the table is the solve per point's."""
    from pipeline.gp import grid as grid_module

    rng = np.random.default_rng(5)
    v = np.clip(np.cumsum(rng.normal(0.0, 0.3, 400)) + 12.0, 0.0, None)
    Z = np.column_stack([v, v + rng.normal(0.0, 0.8, len(v))])
    ls, s2, noise = np.array([0.8, 0.8]), 2.0, 0.5
    d = (Z[:, None, :] - Z[None, :, :]) / ls
    L = np.linalg.cholesky(s2 * np.exp(-0.5 * (d ** 2).sum(-1)) + noise * np.eye(len(Z)))
    gp = PortableGP("exact", Z=Z, w=rng.standard_normal(len(Z)), mean_constant=0.1, outputscale=s2,
                    lengthscale=ls, noise=noise, L=L)
    calls = []
    low = grid_module.separable_variance
    monkeypatch.setattr(grid_module, "separable_variance", lambda *a, **k: calls.append(1) or low(*a, **k))
    fast, _ = tabulate(gp, spacing=0.2)
    slow, _ = tabulate(gp, spacing=0.2, chunk=512)
    assert len(calls) == 1                                   # the first took the low-rank path, the second not
    np.testing.assert_array_equal(fast.table[0], slow.table[0])
    assert np.abs(fast.table[1] - slow.table[1]).max() <= 1e-12
    assert slow.table[1].min() < 0.1 * s2 < slow.table[1].max()  # the variance falls near the support
    monkeypatch.setattr(grid_module, "SEPARABLE_BYTES", 1024)        # its arrays over the budget: a solve per point
    capped, _ = tabulate(gp, spacing=0.2)
    assert len(calls) == 1
    np.testing.assert_array_equal(capped.table[1], slow.table[1])


def on_grid(grid, a):
    """Whether each state lies within the grid lines of ``grid`` (from its lines, not from its own check)."""
    return ((a[:, 0] >= grid.gx[0]) & (a[:, 0] <= grid.gx[-1]) & (a[:, 1] >= grid.gy[0]) & (a[:, 1] <= grid.gy[-1]))


def test_grid_reports_its_interpolation_error_and_is_exact_off_the_grid():
    exact = make_exact_gp()
    grid, err = tabulate(exact, spacing=0.5, margin=2.0)     # the support +- 2 lengthscales: [-8, 38] x [-10, 40]
    probes = np.random.default_rng(4).uniform(-15, 45, (500, 2))
    mg, vg = grid.predict(probes)
    me, ve = exact.predict(probes)
    inside = on_grid(grid, probes)
    assert inside.any() and (~inside).any()
    np.testing.assert_array_equal(mg[~inside], me[~inside])
    # the reported error (measured at its own probes) bounds the error at other states, up to a factor
    assert np.abs(mg - me).max() <= 2 * err.mean_max_abs + 1e-12
    assert np.abs(vg - ve).max() <= 2 * err.var_max_abs + 1e-12
    # bicubic interpolation: halving the spacing divides the error by about 2^4
    fine = tabulate(exact, spacing=0.25, margin=2.0)[1]
    assert fine.mean_max_abs < err.mean_max_abs / 6


def test_bounded_plant_grid_alone_stays_within_its_stated_error(tmp_path):
    """The grid of the default margin is the whole plant: saved and loaded without the exact GP, it
    predicts every state (on and off the grid) within the errors tabulate states, and its size does not
    grow with the GP's training set."""
    exact = make_exact_gp()
    grid, err = tabulate(exact, spacing=0.5)                 # margin 8 lengthscales: off the grid = the prior
    grid.save(tmp_path / "grid.npz")
    alone = GriddedGP.load(tmp_path / "grid.npz")
    assert alone.gp is None and not GriddedGP.needs_gp(tmp_path / "grid.npz")
    pad = 8 * exact.lengthscale.max()
    probes = np.random.default_rng(5).uniform(-pad - 20, 30 + pad + 20, (4000, 2))
    mg, vg = alone.predict(probes)
    me, ve = exact.predict(probes)
    inside = on_grid(alone, probes)
    assert inside.sum() > 100 and (~inside).sum() > 100
    assert np.abs(mg - me)[inside].max() <= 2 * err.mean_max_abs + 1e-12
    assert np.abs(vg - ve)[inside].max() <= 2 * err.var_max_abs + 1e-12
    assert 0 < err.offgrid_mean_bound < 1e-12 and 0 < err.offgrid_var_bound < 1e-12
    assert np.abs(mg - me)[~inside].max() <= err.offgrid_mean_bound
    assert np.abs(vg - ve)[~inside].max() <= err.offgrid_var_bound + 1e-15
    # four times the support points on the same domain: the exact GP's factor grows 16x, the table not at all
    g = np.linspace(0.0, 30.0, 14)
    Z = np.array([(a, b) for a in g for b in g])
    d = (Z[:, None, :] - Z[None, :, :]) / exact.lengthscale
    L = np.linalg.cholesky(exact.outputscale * np.exp(-0.5 * (d**2).sum(-1)) + exact.noise * np.eye(len(Z)))
    bigger = PortableGP("exact", Z=Z, w=np.full(len(Z), 0.01), mean_constant=0.2, outputscale=exact.outputscale,
                        lengthscale=exact.lengthscale, noise=exact.noise, L=L)
    assert L.nbytes == 16 * exact.L.nbytes
    assert tabulate(bigger, spacing=0.5)[1].table_bytes == err.table_bytes == alone.nbytes
    with pytest.raises(ValueError, match="needs the exact GP"):
        tabulate(exact, spacing=0.5, margin=2.0)[0].save(tmp_path / "narrow.npz") or GriddedGP.load(
            tmp_path / "narrow.npz")


@pytest.mark.parametrize("include_noise", [False, True])
def test_a_batch_of_drivers_tables_predicts_each_rollout_as_its_drivers_table_alone(include_noise):
    """MixedGP of wide tables (the prior off each grid, no exact GP) takes one bounds check and one prior for the
    batch: every rollout's mean and variance must be its own driver's GriddedGP.predict, bit for bit, on and off
    each grid; a batch holding a narrow table (the exact GP off its grid) is predicted driver by driver."""
    from pipeline.montecarlo.mixed import MixedGP

    first, second = make_exact_gp(seed=1), make_exact_gp(seed=2)
    second = PortableGP("exact", Z=second.Z + 6.0, w=2.0 * second.w, mean_constant=-0.4, outputscale=1.7,
                        lengthscale=np.array([3.0, 2.5]), noise=0.05,
                        L=np.linalg.cholesky(1.7 * np.exp(-0.5 * ((((second.Z[:, None] - second.Z[None]) /
                                                                      np.array([3.0, 2.5])) ** 2).sum(-1)))
                                             + 0.05 * np.eye(len(second.Z))))
    tables = [tabulate(gp, spacing=1.0)[0] for gp in (first, second)]
    assert all(t.gp is None for t in tables) and tables[0].bounds[1][0] != tables[1].bounds[1][0]
    owner = np.random.default_rng(3).integers(0, 2, 400)
    rng = np.random.default_rng(4)
    pad = 8 * 5.0
    a = rng.uniform(-pad - 15, 36 + pad + 15, (400, 2))        # on either grid, on one only, off both
    inside = np.array([on_grid(tables[k], a[i:i + 1])[0] for i, k in enumerate(owner)])
    assert inside.sum() > 50 and (~inside).sum() > 50
    for batch in (tables, [tables[0], tabulate(second, spacing=1.0, margin=2.0)[0]]):
        mixed = MixedGP(batch, owner)
        assert mixed.tabulated == (batch is tables)
        mean, var = mixed.predict(a, include_noise=include_noise)
        for k, gp in enumerate(batch):
            rows = owner == k
            m_k, v_k = gp.predict(a[rows], include_noise=include_noise)
            assert np.array_equal(mean[rows], m_k) and np.array_equal(var[rows], v_k)
        # and the drivers differ: the first driver's table elsewhere gives other numbers
        assert not np.array_equal(mean[owner == 1], tables[0].predict(a[owner == 1])[0])


def test_grid_spacing_is_halved_until_the_interpolation_error_is_within_tolerance():
    from pipeline.gp.grid import tabulate_within

    exact = make_exact_gp()
    coarse = tabulate(exact, spacing=1.0)[1]
    half = tabulate(exact, spacing=0.5)[1]
    assert half.mean_max_abs < coarse.mean_max_abs
    tol = (coarse.mean_max_abs + half.mean_max_abs) / 2            # met at 0.5, not at 1.0
    grid, err = tabulate_within(exact, spacing=1.0, tolerance=tol)
    assert err.spacing == 0.5 and err.mean_max_abs == half.mean_max_abs and err.mean_max_abs <= tol
    assert tabulate_within(exact, spacing=1.0, tolerance=None)[1].spacing == 1.0
    assert tabulate_within(exact, spacing=1.0, tolerance=0.0, halvings=1)[1].spacing == 0.5   # at most `halvings`


def test_compiled_positive_definite_test_agrees_with_lapack():
    from pipeline.mpc.sqp.convexify import positive_definite

    rng = np.random.default_rng(11)
    verdicts = []
    for _ in range(200):
        M = rng.normal(size=(20, 20))
        W = M @ M.T + rng.uniform(-3.0, 3.0) * np.eye(20)     # some definite, some not
        try:
            np.linalg.cholesky(W)
            lapack = True
        except np.linalg.LinAlgError:
            lapack = False
        verdicts.append(lapack)
        assert positive_definite(W) == lapack
    assert 0 < sum(verdicts) < len(verdicts)     # both kinds were met


def test_sqp_line_search_halves_a_step_until_the_penalty_objective_does_not_increase():
    """With a zero GP mean and no violated rows, the merit is ``0.5 |x|^2`` (H = I, f = 0): from x = 1 a step to
    xq = -3 (objective 4.5 > 0.5) is halved once, to -1 (0.5, not an increase); in the same batch a step from
    0.7 to 0.1 is taken whole, bit for bit."""
    from pipeline.mpc.sqp.merit import line_search
    from pipeline.mpc.sqp.records import GPRows, QPData

    nx, N, soft0, hv0 = 3, 2, 0, 1     # one soft AV row (row 0), N = 2 HV rows (rows 1, 2)
    H, Ax = np.eye(nx), np.zeros((hv0 + N, nx))
    Zs, w, RaX, Ax_hv = np.zeros((1, 2)), np.zeros(1), np.zeros((nx, 2 * N)), np.zeros((N, nx))
    f = np.zeros((2, nx))
    lo = np.full((2, nx + hv0 + N), -1e9)           # the soft rows hold with room
    base, aM = np.full((2, N), 1e9), np.zeros((2, 2 * N))
    x = np.array([[1.0, 0.0, 0.0], [0.7, 0.0, 0.0]])
    xq = np.array([[-3.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    phi_at, full = np.full(2, np.nan), np.ones(2, dtype=bool)
    line_search(np.arange(2), x, xq, phi_at, full, f, lo, base, aM, GPRows(Zs, w, 0.0, RaX, Ax_hv, 0.1, np.ones(N)),
                QPData(H, Ax, np.zeros(hv0 + N, dtype=np.int32), hv0, soft0, 1.0, 1.0, 0.0), 12)
    np.testing.assert_array_equal(x[:, 0], [-1.0, 0.1])
    np.testing.assert_array_equal(phi_at, [0.5, 0.5 * 0.1**2])
    np.testing.assert_array_equal(full, [False, True])
    # the whole step is the QP's solution itself, as when that rollout runs alone: not 0.7 + (0.1 - 0.7), which
    # is 0.09999999999999998 (a batch whose other rollout halved its step used to form it so)
    assert 0.7 + 1.0 * (0.1 - 0.7) != 0.1


def test_psd_part_is_the_eigen_projection():
    """The 2x2 closed form against numpy's eigh: ``V max(lam, 0) V^T``, for definite, indefinite and negative
    matrices."""
    from pipeline.mpc.sqp.convexify import psd_part

    rng = np.random.default_rng(5)
    seen = set()
    for _ in range(500):
        M = rng.normal(size=(2, 2)) * rng.uniform(0.1, 10.0)
        S = 0.5 * (M + M.T)
        lam, V = np.linalg.eigh(S)
        ref = (V * np.maximum(lam, 0.0)) @ V.T
        p00, p01, p11 = psd_part(S[0, 0], S[0, 1], S[1, 0], S[1, 1])
        np.testing.assert_allclose([[p00, p01], [p01, p11]], ref, atol=1e-12 * np.abs(lam).max())
        seen.add(int((lam > 0).sum()))
    assert seen == {0, 1, 2}


def test_convexified_hessian_is_definite_and_leaves_convex_stages_alone():
    """``H + convex_curvature`` has no eigenvalue below ``H``'s least (the stages' parts are semidefinite); where
    every stage's Hessian is semidefinite it is :func:`curvature` bit for bit; ``convexified`` keeps the largest
    fraction of the rest (to the bisection's resolution) that leaves every eigenvalue at the floor."""
    from pipeline.mpc.sqp.convexify import convex_curvature, convexified, curvature

    s = Settings()
    P = Problem("gp", s, ARX, lengthscale=(3.0, 3.0))
    rng = np.random.default_rng(8)
    mu = rng.uniform(0.0, 2.0, size=(1, s.N))
    M = rng.normal(size=(1, s.N, 2, 2))
    indefinite = M + np.swapaxes(M, 2, 3)
    C = curvature(indefinite, mu, P.RaX, s.T)[0]
    indefinite *= 10.0 * np.linalg.eigvalsh(P.H)[-1] / np.abs(np.linalg.eigvalsh(C)).max()
    W = P.H + curvature(indefinite, mu, P.RaX, s.T)[0]
    assert np.linalg.eigvalsh(W)[0] < 0.0                       # the case the convexification is for
    Cp = convex_curvature(indefinite, mu, P.RaX, s.T)[0]
    assert np.linalg.eigvalsh(P.H + Cp)[0] >= P.h_min * (1.0 - 1e-9)
    # as much of the negative curvature as keeps the eigenvalues at the floor or above
    Wt, floor = np.empty_like(W), 0.1 * P.h_min
    t = convexified(P.H, W - P.H, Cp, floor, Wt)
    assert 0.0 < t < 1.0
    assert np.linalg.eigvalsh(Wt)[0] >= floor * (1.0 - 1e-9)
    assert np.linalg.eigvalsh(P.H + Cp + (t + 2.0**-8) * (W - P.H - Cp))[0] < floor   # the bisection's next step
    semidefinite = M @ np.swapaxes(M, 2, 3)
    np.testing.assert_array_equal(convex_curvature(semidefinite, mu, P.RaX, s.T), curvature(semidefinite, mu, P.RaX, s.T))


def _curved_gp(scale=8.0, ls0=3.0, seed=0):
    """A GP mean with strong curvature on a 7 x 7 grid of support points (an SQP meets indefinite Hessians)."""
    rng = np.random.default_rng(seed)
    g = np.linspace(0.0, 30.0, 7)
    Z = np.array([(a, b) for a in g for b in g])
    ls, s2 = np.array([ls0, ls0 * 1.3]), 0.8
    d = (Z[:, None, :] - Z[None, :, :]) / ls
    K = s2 * np.exp(-0.5 * (d**2).sum(-1)) + 1e-8 * np.eye(len(Z))
    return PortableGP("sparse", Z=Z, w=scale * rng.standard_normal(len(Z)), mean_constant=0.1, outputscale=s2,
                      lengthscale=ls, noise=0.05, A=0.5 * np.linalg.inv(K))


def test_sqp_through_indefinite_hessians_reaches_the_ipopt_controls(monkeypatch):
    """Where the Lagrangian's Hessian is indefinite (kind 2) the SQP convexifies it (``convexified``); it still
    converges to the controls IPOPT finds from the same states, and the compiled path gives the same numbers."""
    import pipeline.mpc.qp as qp_module
    import pipeline.mpc.qp_reference as reference

    kinds = []
    prepare = reference.sqp_prepare

    def counting(*args):
        out = prepare(*args)
        kinds.extend(out[2][out[1]].tolist())
        return out

    monkeypatch.setattr(reference, "sqp_prepare", counting)   # the daqp.Model path's iterations
    gp, s = _curved_gp(), Settings()
    loops = {}
    for compiled in (False, True):
        p_av, p_h = initial_positions(2, 20.0)
        ctrl = qp_module.QPController("gp", s, arx=ARX, gp=gp, compiled=compiled)
        loops[compiled] = run_one(ctrl, Plant(ARX, make_gp(), 0.1, p_av, p_h), SCENARIOS["braking"], 25.0, 0.1, s.N,
                                  keep_measurements=True)
    rec = loops[False]
    assert np.bincount(kinds, minlength=3)[2] >= 5 and rec["fallback"].sum() == 0
    for key in ("acc", "iterations", "vh"):
        np.testing.assert_array_equal(loops[True][key], rec[key])
    assert ipopt_control_difference("gp", gp, rec) <= CONTROL_TOL
