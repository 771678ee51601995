"""Stage ``car_following``: the human models on the dataset's pairs, beside published calibrations.

Every model of :mod:`pipeline.study.car_following` is calibrated pooled on the train runs and free-run on the test
runs from their recorded states (the protocol of :mod:`pipeline.hv.pairs`); a GP on top of the spacing model
gives its one-step scores and the free-run band of the gap (:func:`pipeline.study.car_following.band.gp_on_top`).  When the dataset is a pair folder
with published results (``published/`` beside its manifest, as the NGSIM I-80 benchmark has), they are read,
and the toolkit's IDM, Gipps and OVM simulate the published parameters first: the protocol check.  Runs without
positions are left out with one warning line.
"""

import logging

import numpy as np
import pandas as pd

from pipeline.common import config
from pipeline.common.atomic import Staged
from pipeline.common.errors import PipelineError
from pipeline.common.progress import progress
from pipeline.data.pairs import is_pairs, read_published
from pipeline.hv.pairs import PairBatch
from pipeline.report import figures as plots
from pipeline.study.spacing import with_positions
from pipeline.study.car_following.band import gp_on_top
from pipeline.study.car_following.calibration import calibrate_all, protocol_check, score_all, simulate
from pipeline.study.car_following.drivers import driver_fits
from pipeline.study.car_following.plants import plant_export
from pipeline.study.car_following.settings import CarFollowingSettings, vector

log = logging.getLogger(__name__)

MODELS_JSON, METRICS, FIGURE = config.CAR_FOLLOWING_JSON, config.CAR_FOLLOWING_METRICS, config.CAR_FOLLOWING_FIGURE
PLANTS = config.CAR_FOLLOWING_PLANTS
#: the published check that decides whether the protocols agree (issue 43): IDM on its sample-spacing calibration
CHECK = "idm_sample_spacing"


def published_rows(published, names):
    """The published figures on the test pairs ``names``: the published means when they are the whole test set,
    else the means of the published per-pair figures over the same pairs."""
    rows = {}
    for m, pub in published.items():
        for obj, agg in pub["test_aggregate"].items():
            per = pub["per_pair"].get(obj, {})
            same = set(per) == set(names)
            if not same and not all(n in per for n in names):
                continue
            if same:
                row = {"spacing_rmse_mean": agg["spacing_rmse_mean"], "spacing_rmse_median": agg["spacing_rmse_median"],
                       "speed_rmse_mean": agg["speed_rmse_mean"], "collision_free": agg.get("collision_free_frac")}
            else:
                sp = [per[n] for n in names]
                vs = [pub["per_pair_speed"][obj][n] for n in names]
                row = {"spacing_rmse_mean": float(np.mean(sp)), "spacing_rmse_median": float(np.median(sp)),
                       "speed_rmse_mean": float(np.mean(vs)), "collision_free": None}
            rows[f"{m}_{obj}"] = {**row, "pairs": len(names), "all_test_pairs": same}
    return rows


def population_summary(drivers):
    """Percentiles of the train drivers' own ``k_g``, ``g0``, ``h``, their intervals' median widths, how many fits
    stopped on a bound, and how many runs pin nothing (effective samples at most the parameters,
    :func:`pipeline.hv.pairs.interval_ar1`)."""
    out = {"drivers": len(drivers), "at_bound": sum(bool(d["at_bound"]) for d in drivers),
           "effective_samples_median": float(np.median([d["effective_samples"] for d in drivers])),
           "unpinned": sum(d["effective_samples"] <= len(d["parameters"]) for d in drivers)}
    for n in ("k_g", "g0", "h"):
        v = np.array([d["parameters"][n] for d in drivers])
        width = np.array([d["interval"][n][1] - d["interval"][n][0] for d in drivers])
        out[n] = {**{f"p{q}": float(np.percentile(v, q)) for q in (5, 25, 50, 75, 95)},
                  "interval_width_median": float(np.median(width))}
    return out


def speed_range(batch):
    """The 5th and 95th percentiles and the largest of the recorded follower speeds of a batch's samples (m/s)."""
    v = batch.speed[batch.mask()]
    return {"p5": float(np.percentile(v, 5)), "p95": float(np.percentile(v, 95)), "max": float(np.max(v))}


def figure(batch, fits, s, out, bands, rows):
    """The recorded and simulated gap of the test pair whose spacing-model RMSE (``rows``: the spacing model's
    per-pair scores on ``batch``) is the median one, with the spacing model's free-run band (its GP on top)."""
    j = int(np.argsort([r["spacing_rmse"] for r in rows])[len(rows) // 2])
    n = int(batch.lengths[j])
    t = np.arange(n) * s.dt
    traces = {}
    for name, title in (("spacing_model", "spacing model"), ("idm_spacing", "IDM (toolkit, spacing RMSE)")):
        if name in fits:
            g, _ = simulate(fits[name]["kind"], vector(fits[name]), batch, s.dt, s.pade_order)
            traces[title] = g[:n, j]
    name = batch.names[j] if len(batch.names[j]) <= 32 else "..." + batch.names[j][-20:]
    lo, hi = bands[j]
    band = (0.5 * (lo + hi), 0.5 * (hi - lo), f"{100 * s.band_level:.0f} % band, the drivers' spacing models + GP")
    fig = plots.velocity_traces(t, batch.gap[:n, j], traces, title=f"test pair {name}: free-run gap", band=band,
                                ylabel="net gap [m]", measured_label="recorded gap", band_color="tab:blue")
    plots.save(fig, out.path(FIGURE))
    return batch.names[j]


def main(params):
    try:
        s = CarFollowingSettings.from_params(params)
    except ValueError as e:
        raise PipelineError(f"{config.PARAMS_FILE}: {e}") from None
    ds = config.dataset(params)
    runs, without = with_positions(pd.read_parquet(config.RUNS))
    for name, why in without.items():
        log.warning("car_following: %s: %s; left out (velocity only)", name, why)
    split = {r: g.split.iloc[0] for r, g in runs.groupby("run_id", sort=True)}
    train = [r for r, sp in split.items() if sp == "train"]
    test = [r for r, sp in split.items() if sp == "test"]
    result = {"dataset": ds["name"], "without_positions": without, "fitted": bool(train and test)}
    if not (train and test):
        with Staged() as out:
            out.json(MODELS_JSON, result)
            out.json(METRICS, result)
            out.json(PLANTS / "drivers.json", {"drivers": [], "idm": None})
        return result
    frames = {r: g.sort_values("time") for r, g in runs.groupby("run_id", sort=True)}
    batch_train = PairBatch.from_runs([(r, frames[r]) for r in train])
    batch_test = PairBatch.from_runs([(r, frames[r]) for r in test])
    folders = [src["path"] for src in ds["sources"] if is_pairs(src)]
    published = {}
    for folder in folders:
        published.update(read_published(folder))
    check = protocol_check(published, batch_test, s)
    if CHECK in check and not check[CHECK]["within"]:
        log.warning("car_following: the toolkit's IDM on the published %s parameters gives %.3f m against the "
                    "published %.3f m: the protocols differ", CHECK, check[CHECK]["toolkit"], check[CHECK]["published"])
    fits = calibrate_all(batch_train, s, progress=lambda it, total: progress(it, total=total, desc="car_following",
                                                                             unit="fit"))
    drivers = driver_fits(fits["spacing_model"], batch_train, s,
                          progress=lambda it, total: progress(it, total=total, desc="car_following drivers", unit="fit"))
    bands, plants, gp = gp_on_top(fits["spacing_model"], batch_train, batch_test, s, drivers)
    exported, gps = plant_export(drivers, plants, fits, batch_train, s)
    on_test = score_all(fits, batch_test, s)
    on_test["spacing_model_gp"] = gp.pop("free_run_mean")
    on_train = score_all(fits, batch_train, s)
    result.update({
        "train_pairs": len(train), "test_pairs": len(test),
        "protocol_check": check, "protocols_agree": bool(check.get(CHECK, {}).get("within", False)),
        "protocol_tolerance": s.protocol_tolerance,
        "test": {k: v["summary"] for k, v in on_test.items()},
        "train": {k: v["summary"] for k, v in on_train.items()},   # (the GP-corrected run: on the test runs only)
        "published": published_rows(published, batch_test.names),
        "gp": gp,
        "drivers": population_summary(drivers), "driver_interval_level": s.driver_level,
        "train_speed": speed_range(batch_train),
        "plants": {"population": sum(d["population"] for d in exported["drivers"]),
                   "tail": sum(d["tail"] for d in exported["drivers"]), "tail_thresholds": exported["tail"]},
        "test_pairs_scores": {k: v["pairs"] for k, v in on_test.items()},
        "calibration": {k: {kk: f[kk] for kk in ("objective", "aggregate", "value", "evaluations", "at_bound")}
                        for k, f in fits.items()},
    })
    with Staged() as out:
        result["figure_pair"] = figure(batch_test, fits, s, out, bands, on_test["spacing_model"]["pairs"])
        out.json(MODELS_JSON, {"dataset": ds["name"], "models": fits, "drivers": drivers})
        for name, (gp_model, health) in gps.items():
            gp_model.save_to(out.path(PLANTS / name / "portable.npz"), out.path(PLANTS / name / "portable.json"))
            out.json(PLANTS / name / "health.json", health)
        out.json(PLANTS / "drivers.json", exported)
        out.json(METRICS, result)
    return result
