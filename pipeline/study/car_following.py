"""The human models on car-following pairs: each calibrated pooled on the train runs, free-run on the test runs.

The protocol of :mod:`pipeline.hv.pairs`: every model gets one parameter vector from the train pairs by the same
seeded differential evolution, and every test pair is simulated open loop behind its recorded leader from its
recorded state, at the data's sample time.  The models:

* the toolkit's human, eq. (1) with the spacing response (:mod:`pipeline.hv.spacing`, ``lag`` form, ``K = 1``),
  with the standstill gap anchored in part on the pair's initial state (``anchor``,
  :func:`pipeline.hv.pairs.anchored_g0`), and the same without the anchor (issue 22's form);
* eq. (1), velocity only, and eq. (11) as printed (not calibrated);
* IDM, Gipps and OVM (:mod:`pipeline.hv.carfollowing`), once per calibration objective.

Each calibration is one task of :func:`pipeline.common.pool.map_unordered`; a task's result depends on its
inputs and the seed alone, so the numbers do not depend on the number of workers.
"""

import warnings
from dataclasses import dataclass
from functools import partial

import numpy as np

from pipeline import paper
from pipeline.common.pool import map_unordered
from pipeline.common.scoring import rms
from pipeline.hv import carfollowing as cf
from pipeline.hv.identify import at_bounds
from pipeline.hv.pairs import (AGGREGATES, OBJECTIVES, anchored_g0, calibrate, holding_gain, human_free_run,
                               interval_ar1, scores, summary)
from pipeline.hv.spacing import HumanModel, Spacing
from pipeline.hv.tf import HumanTF

TF_NAMES = HumanTF.NAMES                       # K, Tz, gamma, Tw, Td
HUMAN_NAMES = HumanModel.NAMES + ("anchor",)   # ... k_g, g0, h, anchor


@dataclass(frozen=True)
class CarFollowingSettings:
    """The ``car_following`` params section (plus the bounds of eq. 1 and of the spacing model), read once."""

    comparison: tuple
    objectives: tuple
    comparison_aggregate: str
    human_objective: str
    human_aggregate: str
    human_bounds: dict
    tf_bounds: dict
    maxiter: int
    popsize: int
    protocol_tolerance: float
    gp: dict
    gp_subsample: int
    gp_health: dict
    band_samples: int
    band_level: float
    plant_tail: float
    driver_level: float
    plant_tail_speed: float
    workers: int
    backend: str
    dt: float
    pade_order: int
    seed: int

    @classmethod
    def from_params(cls, params):
        from pipeline.common import config

        s = config.section(params, "car_following")
        human = config.section(params, "car_following", "human")
        bounds = {k: tuple(map(float, v)) for k, v in human["bounds"].items()}
        missing = [n for n in HUMAN_NAMES if n not in bounds]
        if missing:
            raise ValueError(f"car_following.human.bounds: missing {', '.join(missing)}")
        unknown = [m for m in s["comparison"]["models"] if m not in cf.MODELS]
        if unknown:
            raise ValueError(f"car_following.comparison.models: unknown {', '.join(unknown)}; use {', '.join(cf.MODELS)}")
        for key, values, allowed in (("comparison.objectives", s["comparison"]["objectives"], OBJECTIVES),
                                     ("comparison.aggregate", [s["comparison"]["aggregate"]], AGGREGATES),
                                     ("human.objective", [human["objective"]], OBJECTIVES),
                                     ("human.aggregate", [human["aggregate"]], AGGREGATES)):
            bad = [v for v in values if v not in allowed]
            if bad:
                raise ValueError(f"car_following.{key}: unknown {', '.join(map(str, bad))}; use {', '.join(allowed)}")
        return cls(comparison=tuple(s["comparison"]["models"]), objectives=tuple(s["comparison"]["objectives"]),
                   comparison_aggregate=s["comparison"]["aggregate"], human_objective=human["objective"],
                   human_aggregate=human["aggregate"], human_bounds=bounds,
                   tf_bounds={k: tuple(map(float, v)) for k, v in config.section(params, "identify", "bounds").items()},
                   maxiter=int(s["optimiser"]["maxiter"]), popsize=int(s["optimiser"]["popsize"]),
                   protocol_tolerance=float(s["protocol_tolerance"]),
                   gp=dict(config.section(params, "gp", "sparse")),
                   gp_subsample=int(config.section(params, "gp_data", "subsample")),
                   gp_health=dict(config.section(params, "gp", "health")),
                   band_samples=int(s["band"]["samples"]), band_level=float(s["band"]["level"]),
                   plant_tail=float(s["plants"]["tail"]), plant_tail_speed=float(s["plants"]["tail_speed"]),
                   driver_level=float(s["driver_intervals"]), workers=int(s["workers"]),
                   backend=s["backend"], dt=float(params["sample_time"]),
                   pade_order=int(config.section(params, "discretise", "pade_order")), seed=int(params["seed"]))


def human_of(x, names=HUMAN_NAMES):
    """``(HumanModel, anchor)`` of a parameter vector over ``names``."""
    d = dict(zip(names, (float(v) for v in x)))
    return HumanModel.from_dict(d, "lag"), d.get("anchor", 0.0)


def simulate(kind, x, batch, dt, pade_order):
    """The free runs ``(gap, speed)`` of model ``kind`` (``human``, ``eq1`` or a :data:`cf.MODELS` name) at ``x``."""
    if kind in cf.MODELS:
        m = cf.from_array(cf.MODELS[kind], x)
        return cf.free_run(m, batch.v_leader, batch.p_leader, batch.x0, batch.v0, batch.lengths, dt)
    model, anchor = human_of(x, names_of(kind))
    with warnings.catch_warnings():   # scipy flags the zero leading numerator coefficient (Tz = 0)
        warnings.simplefilter("ignore")
        return human_free_run(model, batch, dt, anchor=anchor, pade_order=pade_order)


def jobs(s):
    """Every calibration: ``(label, kind, names, bounds, objective, aggregate)``."""
    out = []
    human = [s.human_bounds[n] for n in HUMAN_NAMES]
    out.append(("spacing_model", "human", HUMAN_NAMES, human, s.human_objective, s.human_aggregate))
    plain = human[:-1] + [(0.0, 0.0)]
    out.append(("spacing_model_unanchored", "human", HUMAN_NAMES, plain, s.human_objective, s.human_aggregate))
    out.append(("eq1_velocity_only", "eq1", TF_NAMES, [s.tf_bounds[n] for n in TF_NAMES], s.human_objective,
                s.human_aggregate))
    for m in s.comparison:
        cls = cf.MODELS[m]
        for obj in s.objectives:
            out.append((f"{m}_{obj}", m, cf.names(cls), [cls.BOUNDS[n] for n in cf.names(cls)], obj,
                        s.comparison_aggregate))
    return out


def calibrate_task(item):
    label, kind, names, bounds, objective, aggregate, batch, s = item
    x, value, nfev = calibrate(partial(simulate, kind, dt=s.dt, pade_order=s.pade_order), bounds, batch,
                               objective=objective, aggregate=aggregate, seed=s.seed, maxiter=s.maxiter,
                               popsize=s.popsize)
    parameters = dict(zip(names, (float(v) for v in x)))
    free = [n for n, (lo, hi) in zip(names, bounds) if lo < hi]
    return {"kind": kind, "objective": objective, "aggregate": aggregate, "value": value, "evaluations": nfev,
            "parameters": parameters, "at_bound": at_bounds(parameters, dict(zip(names, bounds)), 0.0, free)}


def calibrate_all(train, s, progress=None):
    """``{label: calibration}`` of every model of :func:`jobs` on the train pairs."""
    js = jobs(s)
    items = [j + (train, s) for j in js]
    it = map_unordered(calibrate_task, items, s.workers, s.backend)
    out = {}
    for n, r in (progress(it, total=len(items)) if progress else it):
        out[js[n][0]] = r
    return {j[0]: out[j[0]] for j in js}


def names_of(kind):
    """The parameter names of a model kind, in the order of its vector."""
    return cf.names(cf.MODELS[kind]) if kind in cf.MODELS else HUMAN_NAMES if kind == "human" else TF_NAMES


def vector(fit):
    """A calibration's parameter vector (its ``parameters`` in the order of :func:`names_of`, whatever the order
    of the dict, e.g. one read back from key-sorted JSON)."""
    return np.array([fit["parameters"][n] for n in names_of(fit["kind"])], dtype=float)


def score_all(fits, batch, s):
    """Per model: its per-pair scores on ``batch`` and their summary; eq. (11) as printed beside the fits."""
    out = {}
    for label, fit in fits.items():
        gap, speed = simulate(fit["kind"], vector(fit), batch, s.dt, s.pade_order)
        rows = scores(gap, speed, batch)
        out[label] = {"summary": summary(rows), "pairs": rows}
    eq11 = HumanTF(**paper.EQ11)
    gap, speed = simulate("eq1", eq11.as_array(), batch, s.dt, s.pade_order)
    rows = scores(gap, speed, batch)
    out["eq11"] = {"summary": summary(rows), "pairs": rows}
    return out


def protocol_check(published, batch, s):
    """The published parameters simulated by the toolkit's own models, on the pairs of ``batch``.

    ``published`` is ``{model: {"theta": {objective: {...}}, "per_pair": {objective: {pair: spacing_rmse}}}}``
    (:func:`pipeline.data.pairs.read_published`).  For each model and objective: the toolkit's mean spacing RMSE
    and the published one over the same pairs, and their relative difference.
    """
    out = {}
    for m, pub in published.items():
        if m not in cf.MODELS:
            continue
        for obj, theta in pub["theta"].items():
            per_pair = pub["per_pair"].get(obj, {})
            if not all(n in per_pair for n in batch.names):
                continue
            model = cf.MODELS[m](**{k: float(v) for k, v in theta.items()})
            gap, speed = cf.free_run(model, batch.v_leader, batch.p_leader, batch.x0, batch.v0, batch.lengths, s.dt)
            ours = summary(scores(gap, speed, batch))["spacing_rmse_mean"]
            theirs = float(np.mean([per_pair[n] for n in batch.names]))
            out[f"{m}_{obj}"] = {"toolkit": ours, "published": theirs, "relative": ours / theirs - 1.0,
                                 "within": bool(abs(ours / theirs - 1.0) <= s.protocol_tolerance)}
    return out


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


def driver_task(item):
    """One driver's ``k_g``, ``g0`` and ``h`` by least squares on its run's gap, the pooled dynamics held."""
    from scipy.optimize import least_squares

    name, batch, start, bounds, s = item
    free = ("k_g", "g0", "h")
    lo = np.array([bounds[n][0] for n in free])
    hi = np.array([bounds[n][1] for n in free])

    def vec(z):
        return np.array([start[n] if n not in free else z[free.index(n)] for n in HUMAN_NAMES[:-1]] + [0.0])

    def residual(z):
        with np.errstate(all="ignore"):
            gap, _ = simulate("human", vec(z), batch, s.dt, s.pade_order)
        r = gap[:batch.lengths[0], 0] - batch.gap[:batch.lengths[0], 0]
        return np.clip(np.nan_to_num(r, nan=1e3), -1e3, 1e3)

    z0 = np.clip([start[n] for n in free], lo, hi)
    res = least_squares(residual, z0, bounds=(lo, hi), x_scale="jac", max_nfev=100)
    parameters = dict(zip(free, (float(v) for v in res.x)))
    low, high, rho, n_eff = interval_ar1(res.jac, res.fun, res.x, lo, hi, s.driver_level)
    return {"pair": name, "parameters": parameters, "spacing_rmse": rms(res.fun), "evaluations": int(res.nfev),
            "at_bound": at_bounds(parameters, bounds, 1e-6, free),
            "interval": {n: [float(a), float(b)] for n, a, b in zip(free, low, high)},
            "residual_rho": rho, "effective_samples": n_eff}


def driver_fits(pooled, train, s, progress=None):
    """Each train driver's own spacing response (:func:`driver_task`), from the pooled fit, on a process pool."""
    start = dict(pooled["parameters"])
    start["g0"] = start["g0"] * (1.0 - start.get("anchor", 0.0))   # the standstill gap the anchor did not take
    items = [(train.names[j], train.single(j), start, s.human_bounds, s) for j in range(len(train.lengths))]
    it = map_unordered(driver_task, items, s.workers, s.backend)
    out = [None] * len(items)
    for n, r in (progress(it, total=len(items)) if progress else it):
        out[n] = r
    return out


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
    res = train_gp("sparse", X, d, s.gp, s.seed, health=s.gp_health, where="car_following")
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


def discrete(model, s):
    """A model's eq. (3) coefficients (and its spacing input's, for a :class:`HumanModel`) at ``s.dt``, as a dict."""
    d = model.discretise(s.dt, s.pade_order)
    arx = d.arx if isinstance(model, HumanModel) else d
    out = {"c": [float(v) for v in arx.c], "b": [float(v) for v in arx.b]}
    if isinstance(model, HumanModel):
        out.update(s=[float(v) for v in d.s], g0=float(d.g0), h=float(d.h))
    return out


def driver_rows(drivers, identified, tf, s, tail, speed):
    """Each driver of :func:`driver_fits` as a plant row (:func:`plant_export`) and the tail's desired-gap cut."""
    identified = set(identified)

    def desired(p):
        return p["g0"] + p["h"] * speed

    cut = float(np.quantile([desired(drivers[i]["parameters"]) for i in sorted(identified)], tail))
    rows = []
    for i, dr in enumerate(drivers):
        p = dr["parameters"]
        rows.append({"name": dr["pair"], **discrete(HumanModel(tf, Spacing(**p), "lag"), s), "k_g": float(p["k_g"]),
                     "desired_gap": float(desired(p)), "population": i in identified,
                     "tail": i in identified and desired(p) <= cut})
    return rows, cut


def plant_export(drivers, plants, fits, train, s):
    """The train drivers as Monte-Carlo plants, and the controllers' models of them (:mod:`pipeline.montecarlo.plants`,
    kinds ``car_following`` and ``car_following_idm``).

    * Each driver's spacing model discretised at ``s.dt`` (eq. 3 with the spacing input,
      :class:`pipeline.hv.spacing.DiscreteHuman`), flagged ``population`` (its fit stopped on no bound: the band's
      population) and ``tail`` (in the population, a desired gap ``g0 + h v`` at ``s.plant_tail_speed`` at or
      below the population's ``s.plant_tail`` quantile: the shortest headways at the platoon's speeds, which these drivers' data do
      not reach); they share the population's GP (``gp``) and its AR(1) coefficient.
    * The calibrated IDM (spacing objective), a deterministic human.
    * What the controllers facing them predict, identified on the same train pairs from their recorded runs:
      ``controller``, eq. (1) velocity only (the pooled ``eq1_velocity_only`` fit) with a GP on its eq. (10) rows
      (:func:`discrepancy_gp`); ``controller_gap``, the pooled spacing model (its standstill gap the train pairs'
      mean anchored one) with the GP on top of it; and the AR(1) coefficients of both GPs' residuals, in the form of
      ``models/plants/residuals.json``.

    Returns ``(drivers.json document, {directory name: (portable GP, health)})``.
    """
    tail, speed = s.plant_tail, s.plant_tail_speed
    rows, cut = driver_rows(drivers, plants["identified"], plants["pooled_tf"], s, tail, speed)
    idm = next((f for f in fits.values() if f["kind"] == "idm" and f["objective"] == "spacing"), None)
    eq1 = fits["eq1_velocity_only"]
    _, v_eq1 = simulate(eq1["kind"], vector(eq1), train, s.dt, s.pade_order)
    gp_v, rho_v, res_v, _ = discrepancy_gp(train, v_eq1, s)
    gap = plants["gap_controller"]
    doc = {"dt": s.dt, "tail": {"quantile": tail, "speed": speed, "desired_gap": cut},
           "drivers": rows, "rho": plants["rho"],
           "idm": None if idm is None else {"parameters": idm["parameters"], "values": vector(idm).tolist()},
           "controllers": {"velocity": discrete(HumanTF(**eq1["parameters"]), s),
                           "gap": discrete(gap["model"], s)},
           "residuals": {"pooled": {"rho": rho_v}, "lodo": {}, "gap": {"pooled": {"rho": gap["rho"]}, "lodo": {}}}}
    return doc, {"gp": (plants["gp"], plants["health"]), "controller": (gp_v, res_v.health),
                 "controller_gap": (gap["gp"], gap["health"])}
