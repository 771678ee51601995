"""Monte-Carlo closed loop: stochastic plant, seeding across processes, confidence intervals."""

import dataclasses

import numpy as np
import pytest
from joblib import Parallel, delayed
from scipy import stats as sps

from pipeline import paper
from pipeline.montecarlo import tasks as distribute
from pipeline.montecarlo import stats
from pipeline.gp.portable import PortableGP
from pipeline.hv.tf import HumanTF
from pipeline.mpc.engine import make_controller, run_one
from pipeline.mpc.plant import Plant, initial_positions
from pipeline.montecarlo.rollouts import rollout_rng, rollouts, summarise
from pipeline.mpc.settings import Settings
from pipeline.montecarlo.plants import HVModel
from helpers import make_gp

ARX = HumanTF(**paper.EQ11).discretise(paper.T)
BRAKING = [[0, 20], [2, 10]]


class ZeroVariance:
    """A GP with the mean of ``gp`` and no uncertainty at all."""

    noise = 0.0

    def __init__(self, gp):
        self.gp = gp

    def predict(self, a, include_noise=False, rowwise=False):
        mean, var = self.gp.predict(a)
        return mean, np.zeros_like(var)


def far_gp(mean, outputscale, noise):
    """Support point far from any state: constant mean, predictive variance ``outputscale + noise``."""
    return PortableGP("exact", Z=np.array([[1e4, 1e4]]), w=np.zeros(1), mean_constant=mean, outputscale=outputscale,
                      lengthscale=np.ones(2), noise=noise, L=np.array([[np.sqrt(outputscale + noise)]]))


def test_zero_variance_plant_reproduces_the_deterministic_closed_loop():
    gp = make_gp()
    s = Settings()
    ctrl = make_controller("gp", s, arx=ARX, gp=gp)
    p_av, p_h = initial_positions(2, 20.0)
    det = run_one(ctrl, Plant(arx=ARX, gp=gp, T=0.1, p_av=p_av, p_h=p_h), BRAKING, 4.0, 0.1, s.N)
    summary, gap = rollouts(ctrl, ARX, ZeroVariance(gp), s, BRAKING, 4.0, 20.0, rngs=[np.random.default_rng(5)],
                            correlation=0.7, exclude_start=1.0)
    np.testing.assert_array_equal(gap[0], det["p_av"][:, -1] - det["ph"])
    assert summary["distance_hv"][0] == det["final"]["p_h"] - p_h
    # and with variance the draws do move the HV
    _, noisy = rollouts(ctrl, ARX, gp, s, BRAKING, 4.0, 20.0, rngs=[np.random.default_rng(5)], exclude_start=1.0)
    assert np.abs(noisy - gap).max() > 1e-3


def deviations(gp, steps=20000, **plant_kw):
    """The plant HV's deviation from ARX + GP mean over ``steps`` steps with the AV at rest."""
    plant = Plant(arx=ARX, gp=gp, T=0.1, p_av=[0.0], p_h=-20.0, rngs=[np.random.default_rng(3)], **plant_kw)
    dev = []
    for _ in range(steps):
        plant.step([0.0])
        dev.append(plant.vh_actual[0] - plant.vh_hist[0, 0] - gp.mean_constant)
    return np.asarray(dev)


@pytest.mark.parametrize("rho", [0.0, 0.8])
def test_plant_draws_have_the_predictive_spread_and_correlation(rho):
    # mean 10 m/s keeps the clamp at 0 away; sd = sqrt(0.3 + 0.2)
    gp = far_gp(10.0, 0.3, 0.2)
    dev = deviations(gp, correlation=rho)
    assert dev.std() == pytest.approx(np.sqrt(0.5), rel=0.03)
    assert np.corrcoef(dev[1:], dev[:-1])[0, 1] == pytest.approx(rho, abs=0.03)
    # latent variance only
    assert deviations(gp, include_noise=False).std() == pytest.approx(np.sqrt(0.3), rel=0.03)


def tiny_task(tmp_path, indices):
    gp = make_gp()
    gp.save(tmp_path)
    m = HVModel("toy", ARX.c, ARX.b, str(tmp_path))
    return distribute.Task("braking", "own", "gp", Settings(), m, m, tuple(map(tuple, BRAKING)), 3.0, 20.0, 1.0,
                           0.5, True, 0, tuple(indices))


def same_rollouts(a, b):
    """Two :class:`TaskResult` lists hold the same rollouts, bit for bit (timings aside)."""
    ra = {i: (r.summary, r.gaps[k]) for r in a for k, i in enumerate(r.indices)}
    rb = {i: (r.summary, r.gaps[k]) for r in b for k, i in enumerate(r.indices)}
    assert sorted(ra) == sorted(rb)
    for i in ra:
        np.testing.assert_array_equal(ra[i][1], rb[i][1])
    for ta in a:
        for tb in b:
            common = [i for i in ta.indices if i in tb.indices]
            for i in common:
                ka, kb = list(ta.indices).index(i), list(tb.indices).index(i)
                for key in ta.summary:
                    assert ta.summary[key][ka] == tb.summary[key][kb], (i, key)


def test_same_seed_same_rollout_in_a_worker_process_in_the_main_process_and_in_any_chunk(tmp_path):
    task = tiny_task(tmp_path, [0, 1, 2])
    main = distribute.run_task(task)
    worker = Parallel(n_jobs=2, backend="loky")(delayed(distribute.run_task)(task) for _ in range(2))
    # one task per rollout, in another order: the same numbers (no warm start carried between rollouts,
    # and a rollout's numbers do not depend on the other rollouts of its lockstep batch)
    split = Parallel(n_jobs=2, backend="loky")(delayed(distribute.run_task)(dataclasses.replace(task, indices=(i,)))
                                               for i in (2, 0, 1))
    for res in worker:
        same_rollouts([main], [res])
    same_rollouts([main], split)
    # different rollouts differ
    assert not np.array_equal(main.gaps[0], main.gaps[1])


def test_rollout_streams_depend_on_scenario_plant_and_index_only():
    a = rollout_rng(0, "braking", "own", 3).standard_normal(4)
    np.testing.assert_array_equal(a, rollout_rng(0, "braking", "own", 3).standard_normal(4))
    assert not np.array_equal(a, rollout_rng(0, "braking", "own", 4).standard_normal(4))
    assert not np.array_equal(a, rollout_rng(0, "constant", "own", 3).standard_normal(4))


@pytest.mark.parametrize("k,n,low,high", [(5, 10, 0.187086, 0.812914), (0, 20, 0.0, 1 - 0.025 ** (1 / 20)),
                                          (20, 20, 0.025 ** (1 / 20), 1.0),
                                          (1, 50, sps.beta.ppf(0.025, 1, 50), sps.beta.ppf(0.975, 2, 49))])
def test_clopper_pearson_against_known_binomial_intervals(k, n, low, high):
    # 5/10: the textbook exact interval; k = 0 or n: the closed form (a/2)^(1/n); 1/50: beta quantiles
    lo, hi = stats.proportion_ci(k, n, 0.95)
    assert lo == pytest.approx(low, abs=2e-6)
    assert hi == pytest.approx(high, abs=2e-6)


def test_clopper_pearson_never_undercovers():
    # exact coverage: sum of binomial probabilities of the k whose interval contains p
    n = 30
    ints = [stats.proportion_ci(k, n) for k in range(n + 1)]
    for p in np.linspace(0.01, 0.99, 49):
        cover = sum(sps.binom.pmf(k, n, p) for k, (lo, hi) in enumerate(ints) if lo <= p <= hi)
        assert cover >= 0.95 - 1e-12


def test_bootstrap_interval_of_a_mean_matches_the_normal_theory_interval():
    x = np.random.default_rng(0).normal(3.0, 2.0, 400)
    lo, hi = stats.bootstrap_ci(x, np.mean, resamples=4000, seed=1)
    half = 1.96 * x.std(ddof=1) / np.sqrt(len(x))
    assert lo == pytest.approx(x.mean() - half, abs=0.1 * half)
    assert hi == pytest.approx(x.mean() + half, abs=0.1 * half)
    assert stats.bootstrap_ci(np.zeros(10)) == (0.0, 0.0)


def test_summary_counts_and_compares_with_p_def():
    rows = [{"collision": i < 2, "run_gap_ok": i >= 5, "frac_steps_gap_ok": 0.9 + 0.01 * (i % 5), "min_gap": 10.0 + i,
             "distance_av1": 400.0, "distance_hv": 380.0, "slack_total": 0.0, "steps_with_slack": 0,
             "solver_failures": 0, "seconds": 1.0} for i in range(40)]
    m = summarise(rows, p_def=0.95)
    assert m["collision_rate"]["count"] == 2 and m["collision_rate"]["value"] == 0.05
    assert (m["collision_rate"]["ci_low"], m["collision_rate"]["ci_high"]) == pytest.approx(stats.proportion_ci(2, 40))
    assert m["p_run_gap_ok"]["value"] == 35 / 40
    assert m["p_run_gap_ok"]["p_value_below_p_def"] == pytest.approx(sps.binom.cdf(35, 40, 0.95))
    assert m["min_gap_p5"]["value"] == pytest.approx(np.percentile(10.0 + np.arange(40), 5))
    assert m["p_step_gap_ok"]["value"] == pytest.approx(0.92)
    assert m["p_step_gap_ok"]["meets_p_def"] is False


def test_summary_counts_the_rollouts_whose_hv_reached_the_speed_limit():
    """Rollouts at the limit and their share of the steps below Delta, counted by hand; and those whose AVs did."""
    speeds = [35.0, 30.0, 35.0, 20.0, 36.0]
    av = [35.0, 34.99, 35.0 - 1e-9, 25.0, 35.0]
    frac = [0.8, 0.9, 1.0, 0.95, 0.7]
    rows = [{"collision": i == 4, "run_gap_ok": f == 1.0, "frac_steps_gap_ok": f, "min_gap": 10.0,
             "distance_av1": 400.0, "distance_hv": 380.0, "slack_total": 0.0, "steps_with_slack": 0,
             "solver_failures": 0, "hv_speed_max": v, "av_speed_max": a}
            for i, (v, a, f) in enumerate(zip(speeds, av, frac))]
    m = summarise(rows, p_def=0.95, resamples=50, v_max=35.0)
    assert m["rollouts_av_at_v_max"] == 3
    assert m["rollouts_hv_at_v_max"] == 3 and m["collisions_hv_beyond_v_max"] == 1
    assert m["violation_share_hv_at_v_max"] == pytest.approx((0.2 + 0.0 + 0.3) / (0.2 + 0.1 + 0.05 + 0.3))
    assert "rollouts_hv_at_v_max" not in summarise(rows, p_def=0.95, resamples=50)
