"""The GP on top of the pooled spacing model (eq. 10 rows from its free run) and the free-run band of the gap.

:func:`gp_on_top` trains a sparse GP on the eq. (10) rows of the model's free run on the train pairs, scores
it one step ahead on the test pairs (eq. 9b) and draws seeded runs of the GP-corrected model
(:func:`gap_band`, :func:`corrected_runs`): each run's spacing parameters from a train driver's own fit
(:class:`Population`), the GP mean plus an AR(1) draw on top, the spacing error from the actual gap.
"""

import numpy as np

from pipeline.hv.pairs import (
    anchored_g0,
    holding_gain,
    human_free_run,
    scores,
    summary,
)
from pipeline.hv.spacing import HumanModel, Spacing
from pipeline.study.car_following.calibration import simulate
from pipeline.study.car_following.settings import human_of, names_of, vector


def discrepancy_rows(batch, free_speed, subsample=1):
    """Eq. (10) on pairs, the model's free run in place of eq. (3)'s: inputs ``(v_H(k-1), v_L(k-1))`` measured,
    target ``d_k = v_H(k) - v_model(k)``, samples ``k >= 1`` of every pair, every ``subsample``-th.

    Returns ``X`` (n, 2), ``d`` (n,) and the pair of each row (n,).
    """
    X, d, pair = [], [], []
    for j, n in enumerate(batch.lengths):
        k = np.arange(1, n)[::subsample]
        X.append(np.column_stack([batch.speed[k - 1, j], batch.v_leader[k - 1, j]]))
        d.append(batch.speed[k, j] - free_speed[k, j])
        pair.append(np.full(len(k), j))
    return np.concatenate(X), np.concatenate(d), np.concatenate(pair)


def gap_band(gp, rho, population, batch, j, samples, level, rng, dt):
    """The central ``level`` band of the gaps of :func:`corrected_runs`: ``(low, high)``, shape (n,) each."""
    gaps, _ = corrected_runs(gp, rho, population, batch, j, samples, rng, dt)
    q = 0.5 * (1.0 - level)
    return np.quantile(gaps, q, axis=1), np.quantile(gaps, 1.0 - q, axis=1)


def corrected_runs(gp, rho, population, batch, j, samples, rng, dt):
    """The free-run band of pair ``j``'s gap: ``samples`` runs of the GP-corrected model behind the recorded leader.

    Each run is the Monte-Carlo plants' human (:mod:`pipeline.mpc.plant`) from the pair's recorded state: the
    model's recursion (:func:`pipeline.hv.arx.recursion`) on its own velocity states, the actual velocity that
    state plus ``mu(a_{k-1}) + sqrt(Sigma(a_{k-1}) + sigma^2) z_k`` at ``a_{k-1} = (model state, v_L)`` (bounded
    below by zero), ``z`` a stationary AR(1) sequence of coefficient ``rho``; the position the trapezoid of the
    actual velocity, and the spacing error of the actual gap and velocity, so the model's answer to the gap
    acts on every deviation.  With no draws and a zero mean it is :func:`pipeline.hv.pairs.human_free_run`.

    Parameters
    ----------
    population : Population
        The models the runs draw from (one drawn per run, uniformly, from ``rng``), all with the same dynamics.
    rng : numpy.random.Generator, optional
        ``None``: no draws, the GP's mean alone (one run per model when ``samples`` is the population's size).

    Returns
    -------
    gaps, speeds : ndarray, shape (n, samples)
        Each run's gap and actual velocity at each sample time.
    """
    from pipeline.hv.arx import recursion

    n = int(batch.lengths[j])
    v0 = float(batch.v0[j])
    pick = np.arange(samples) % len(population.g0) if rng is None else rng.integers(len(population.g0), size=samples)
    sc = tuple(population.s[i][pick] for i in range(4))
    g0 = population.g0_of(batch, j)[pick]
    h = population.h[pick]
    vh = [np.full(samples, v0) for _ in range(4)]
    ul = [np.full(samples, v0 / population.gain) for _ in range(4)]
    e = [np.zeros(samples) for _ in range(4)]
    p = np.full(samples, float(batch.x0[j]))
    z = np.zeros(samples)
    c = np.sqrt(1.0 - rho * rho)
    gaps, speeds = np.empty((n, samples)), np.empty((n, samples))
    v_prev = None
    for k in range(n):
        y = np.maximum(recursion(population.c, population.b, vh, ul, sc, e), 0.0)
        if k:
            mean, var = gp.predict(np.column_stack([vh[0], np.full(samples, batch.v_leader[k - 1, j])]),
                                   include_noise=True)
            if rng is not None:
                draw = rng.standard_normal(samples)
                z = draw if k == 1 else rho * z + c * draw
            v = np.maximum(y + mean + np.sqrt(var) * z, 0.0)
            p = p + 0.5 * dt * (v_prev + v)
        else:
            v = y
        gaps[k] = batch.p_leader[k, j] - p
        speeds[k] = v
        vh = [y, vh[0], vh[1], vh[2]]
        ul = [np.full(samples, batch.v_leader[k, j]), ul[0], ul[1], ul[2]]
        e = [gaps[k] - g0 - h * v, e[0], e[1], e[2]]
        v_prev = v
    return gaps, speeds


class Population:
    """Spacing models that share one dynamics (eq. 1's ``c``, ``b``) and differ in ``k_g``, ``g0``, ``h``.

    ``models``: :class:`pipeline.hv.spacing.HumanModel` with the same ``tf``; ``anchor``: the share of each
    model's standstill gap taken from a pair's initial gap (:func:`pipeline.hv.pairs.anchored_g0`).
    """

    def __init__(self, models, dt, pade_order=2, anchor=0.0):
        ds = [m.discretise(dt, pade_order) for m in models]
        self.c, self.b = ds[0].arx.c, ds[0].arx.b
        self.gain = holding_gain(ds[0].arx)
        self.s = np.array([d.s for d in ds]).T          # (4, models)
        self.g0 = np.array([d.g0 for d in ds])
        self.h = np.array([d.h for d in ds])
        self.anchor = float(anchor)

    def g0_of(self, batch, j):
        """Each model's standstill gap on pair ``j`` of ``batch`` (:func:`pipeline.hv.pairs.anchored_g0`)."""
        return anchored_g0(self.g0, self.h, self.anchor, batch.gap[0, j], batch.v0[j])


def discrepancy_gp(train, free_speed, s):
    """The sparse GP (params ``gp.sparse``, checked by ``gp.health``) on the train pairs' eq. (10) rows from the
    free run ``free_speed`` (every ``gp_data.subsample``-th, :func:`discrepancy_rows`), and the AR(1) coefficient of
    its standardised residuals on every row (:func:`pipeline.gp.residuals.ar1`, per pair).

    Returns ``(portable GP, rho, training result, rows trained on)``.
    """
    from pipeline.gp.export import to_portable
    from pipeline.gp.residuals import ar1
    from pipeline.gp.train import fit as train_gp

    X, d, _ = discrepancy_rows(train, free_speed, s.gp_subsample)
    res = train_gp(s.gp, X, d, s.seed, where="car_following")
    gp = to_portable("sparse", res.model, res.likelihood, X)
    Xa, da, pa = discrepancy_rows(train, free_speed)
    mean, var = gp.predict(Xa, include_noise=True)
    rho = ar1([((da - mean) / np.sqrt(var))[pa == j] for j in range(len(train.lengths))])["rho"]
    return gp, float(rho), res, len(d)


def gp_on_top(fit, train, test, s, drivers):
    """The GP on top of a calibrated model (eq. 10 with its free run): one-step scores and free-run bands.

    A sparse GP (params ``gp.sparse``, checked by ``gp.health``) is trained on the train pairs' discrepancy rows
    (:func:`discrepancy_rows`, every ``gp_data.subsample``-th).  On the test pairs: the one-step prediction of eq. (9b),
    ``v_model(k) + mu(a_{k-1})`` at the measured state, its RMSE beside the model's and its +/-2 sigma coverage
    (predictive variance of a measurement); and two free-run bands of the gap (:func:`gap_band`,
    ``car_following.band.samples`` seeded runs per pair, the GP's draws AR(1)-correlated with the coefficient of the
    train pairs' standardised residuals, :func:`pipeline.gp.residuals.ar1`), each with the share of the recorded gap
    samples inside it: ``band``, every run a train driver drawn at random with its own ``k_g``, ``g0`` and ``h``
    (``drivers``: :func:`driver_fits`; the drivers whose fit stopped on no bound),
    the population a test driver comes from, and a second GP trained on what
    the drivers' own models leave (the within-driver discrepancy, so that the drivers' differences are not counted
    twice); ``band_pooled``, every run the pooled model with the first GP.

    Returns ``(bands, plants, metrics)``: the population's bands (for a figure); the population's parts for the
    Monte-Carlo plants (:func:`plant_export`): its GP, that GP's health, the indices of the drivers in it and the
    pooled dynamics; and the metrics.
    """
    kind, x = fit["kind"], vector(fit)
    model, anchor = human_of(x, names_of(kind))
    _, v_tr = simulate(kind, x, train, s.dt, s.pade_order)
    gap_te, v_te = simulate(kind, x, test, s.dt, s.pade_order)
    samples, level = s.band_samples, s.band_level
    gp, rho, res, rows_used = discrepancy_gp(train, v_tr, s)
    own = [HumanModel(model.tf, Spacing(**dr["parameters"]), "lag") for dr in drivers]
    v_own = np.full(train.speed.shape, np.nan)
    for j, n in enumerate(train.lengths):   # each train driver's own model on its own run
        v_own[:n, j] = human_free_run(own[j], train.single(j), s.dt, pade_order=s.pade_order)[1][:, 0]
    gp_own, rho_own, res_own, _ = discrepancy_gp(train, v_own, s)
    Xt, dt_, pt = discrepancy_rows(test, v_te)
    mean, var = gp.predict(Xt, include_noise=True)
    err_model, err_gp = dt_, dt_ - mean
    pooled = Population([model], s.dt, s.pade_order, anchor)
    identified = [i for i, dr in enumerate(drivers) if not dr["at_bound"]] or list(range(len(drivers)))
    population = Population([own[i] for i in identified], s.dt, s.pade_order)
    rows, inside, bands = [], {"pooled": [], "population": []}, []
    for j, n in enumerate(test.lengths):
        rec = test.gap[:n, j]
        m = pt == j
        row = {"pair": test.names[j], "rmse_model": float(np.sqrt(np.mean(err_model[m] ** 2))),
               "rmse_model_gp": float(np.sqrt(np.mean(err_gp[m] ** 2))),
               "coverage_2sigma": float(np.mean(np.abs(err_gp[m]) <= 2.0 * np.sqrt(var[m])))}
        for name, g, r, pop in (("population", gp_own, rho_own, population), ("pooled", gp, rho, pooled)):
            lo, hi = gap_band(g, r, pop, test, j, samples, level, np.random.default_rng([s.seed, j]), s.dt)
            if name == "population":
                bands.append((lo, hi))
            ok = (rec >= lo) & (rec <= hi)
            inside[name].append(ok)
            row[f"band_{name}_coverage"] = float(np.mean(ok))
            row[f"band_{name}_width_mean"] = float(np.mean(hi - lo))
        rows.append(row)

    gap_mean, speed_mean = np.full(test.gap.shape, np.nan), np.full(test.gap.shape, np.nan)
    for j, n in enumerate(test.lengths):
        g, v = corrected_runs(gp, rho, pooled, test, j, 1, None, s.dt)
        gap_mean[:n, j], speed_mean[:n, j] = g[:, 0], v[:, 0]
    corrected = scores(gap_mean, speed_mean, test)

    def band(name):
        return {"coverage": float(np.mean(np.concatenate(inside[name]))),
                "coverage_per_pair_median": float(np.median([r[f"band_{name}_coverage"] for r in rows])),
                "width_mean": float(np.mean([r[f"band_{name}_width_mean"] for r in rows]))}

    g0_mean = float(np.mean(anchored_g0(model.spacing.g0, model.spacing.h, anchor, train.gap[0], train.v0)))
    gap_model = HumanModel(model.tf, Spacing(model.spacing.k_g, g0_mean, model.spacing.h), "lag")
    plants = {"gp": gp_own, "health": res_own.health, "rho": rho_own, "identified": identified, "pooled_tf": model.tf,
              "gap_controller": {"model": gap_model, "gp": gp, "rho": rho, "health": res.health}}
    return bands, plants, {
        "variant": "sparse", "train_rows": int(rows_used), "rho": rho, "samples": int(samples), "level": level,
        "population_gp": {"rho": rho_own, "noise": float(gp_own.noise), "outputscale": float(gp_own.outputscale),
                          "lengthscale": [float(v) for v in gp_own.lengthscale], "health": res_own.health},
        "one_step": {"rmse_model_mean": float(np.mean([r["rmse_model"] for r in rows])),
                     "rmse_model_gp_mean": float(np.mean([r["rmse_model_gp"] for r in rows])),
                     "coverage_2sigma": float(np.mean(np.abs(err_gp) <= 2.0 * np.sqrt(var)))},
        "band": band("population"), "band_pooled": band("pooled"), "drivers_in_population": len(identified),
        "free_run_mean": {"summary": summary(corrected), "pairs": corrected},
        "health": res.health, "noise": float(gp.noise), "outputscale": float(gp.outputscale),
        "lengthscale": [float(v) for v in gp.lengthscale], "pairs": rows, "seconds": float(res.seconds),
    }
