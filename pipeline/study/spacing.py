"""Does the human answer to the gap?  The spacing model's fits, intervals and held-out scores.

The fits of :func:`pipeline.hv.identify_spacing.fit_spacing` that the stage
``identify_spacing`` makes, as independent tasks on a process pool:

* **pooled**: the runs of ``subset`` (train), with a bootstrap over those runs for
  every parameter's interval;
* **drivers**: each driver's runs (all splits, as eq. 1's per-driver fits), with a
  bootstrap over the driver's runs;
* **datasets** and **leave_one_driver_out**: the groups of :mod:`pipeline.study.groups`;
* **held_out**: each driver's ``subset`` runs alone (drivers with runs outside it), scored on the others.

Every fit starts from the pooled fit (the pooled fit from ``initial`` and random
starts); a bootstrap resample is one task, seeded by its number alone.  Runs
without positions cannot show a gap: they are left out, named by dataset
(:func:`with_positions`), and their models stay velocity-only.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.common.pool import map_unordered
from pipeline.common.progress import progress
from pipeline.hv.identify import at_bounds
from pipeline.hv.identify_spacing import NAMES, GapTrace, fit_spacing, interval, scores
from pipeline.hv.spacing import HumanModel
from pipeline.study.groups import run_groups


@dataclass(frozen=True)
class SpacingSettings:
    """The ``identify_spacing`` params section, read once (:meth:`from_params`)."""

    subset: str
    form: str
    gap_weight: float
    fixed: dict
    bounds: dict
    initial: dict
    n_starts: int
    group_starts: int
    max_nfev: int
    resamples: int
    resample_nfev: int
    resample_tol: float
    driver_resamples_up_to: int
    kfold_above: int
    folds: int
    level: float
    workers: int
    backend: str
    dt: float
    pade_order: int
    seed: int

    @classmethod
    def from_params(cls, params):
        from pipeline.common import config
        p = config.section(params, "identify_spacing")
        b = p["bootstrap"]
        g = config.section(params, "identify", "groups")
        return cls(subset=p["subset"], form=p["form"], gap_weight=float(p["gap_weight"]), fixed=dict(p["fixed"]),
                   bounds={k: tuple(map(float, v)) for k, v in p["bounds"].items()}, initial=dict(p["initial"]),
                   n_starts=int(p["n_starts"]), group_starts=int(p["group_starts"]), max_nfev=int(p["max_nfev"]),
                   resamples=int(b["resamples"]), resample_nfev=int(b["max_nfev"]), resample_tol=float(b["tolerance"]),
                   driver_resamples_up_to=int(b["drivers_up_to"]), kfold_above=g.get("kfold_above"),
                   folds=g.get("folds", 10), level=float(b["level"]), workers=int(p.get("workers", 1)),
                   backend=p.get("backend", "loky"), dt=float(params["sample_time"]),
                   pade_order=int(config.section(params, "discretise", "pade_order")), seed=int(params["seed"]))

    @property
    def free(self):
        return [n for n in NAMES if n not in self.fixed]


def with_positions(runs):
    """``(runs with positions, {dataset: reason})``: runs whose positions are missing or not finite are left out."""
    cols = ("p_leader", "p_follower")
    if not all(c in runs for c in cols):
        return runs.iloc[:0], {Path(s).name: "no positions in the log" for s in sorted(runs.source.unique())}
    ok = runs.groupby("run_id")[list(cols)].transform(lambda x: np.isfinite(x).all()).all(axis=1)
    dropped = {}
    for s, part in runs[~ok].groupby("source"):
        dropped[Path(s).name] = f"no positions in {part.run_id.nunique()} run(s): {', '.join(sorted(part.run_id.unique()))}"
    return runs[ok], dropped


def fit_task(job):
    """One fit (a task of :func:`fit_all`): ``(traces, settings, start, n_starts, max_nfev, tol[, only])``."""
    traces, s, start, n_starts, max_nfev, tol, *only = job
    f = fit_spacing(traces, s.dt, s.bounds, start, s.gap_weight, s.form, n_starts=n_starts, seed=s.seed,
                    pade_order=s.pade_order, max_nfev=max_nfev, fixed=s.fixed, tol=tol, only=only[0] if only else None)
    return {"model": f.model.to_dict(), "objective_rmse": f.rmse, "starts": f.starts}


def _resample(n, seed, i):
    """Resample ``i``: ``n`` run numbers drawn with replacement from ``default_rng([seed, i])``."""
    return np.random.default_rng([seed, i]).integers(0, n, n)


def _run(jobs, s, desc):
    out = [None] * len(jobs)
    with progress(total=len(jobs), desc=desc, unit="fit") as bar:
        for n, r in map_unordered(fit_task, jobs, s.workers, s.backend):
            out[n] = r
            bar.update(1)
    return out


def fit_all(runs, s):
    """Every fit of the module doc: ``pooled``, ``drivers``, ``datasets``, ``leave_one_driver_out``, ``held_out``,
    and each run's ``split`` and ``driver``."""
    traces = {r: GapTrace.from_frame(g) for r, g in runs.groupby("run_id")}
    split = runs.groupby("run_id").split.first()
    driver = runs.groupby("run_id").driver.first()
    fit_ids = sorted(r for r in traces if split[r] == s.subset or s.subset == "all")
    if not fit_ids:
        raise ValueError(f"no runs with positions in subset {s.subset!r}")
    # the pooled fit's starts as tasks of their own; the best one is the pooled fit
    tried = _run([([traces[r] for r in fit_ids], s, s.initial, s.n_starts, s.max_nfev, 1e-8, i)
                  for i in range(s.n_starts)], s, "spacing pooled")
    best = min(tried, key=lambda r: r["objective_rmse"])
    pooled = {**best, "starts": [st for r in tried for st in r["starts"]]}
    start = pooled["model"]

    groups, held = run_groups(runs, s.kfold_above, s.folds)
    own = {d: [r for r in ids if r in fit_ids] for d, ids in groups["drivers"].items()}
    own = {d: ids for d, ids in own.items() if ids and len(ids) < len(groups["drivers"][d])}
    todo = [(kind, name, ids) for kind, named in groups.items() for name, ids in named.items()]
    todo += [("held_out", d, ids) for d, ids in own.items()]
    jobs = [([traces[r] for r in ids], s, start, s.group_starts, s.max_nfev, 1e-8) for _, _, ids in todo]
    # the bootstraps: the pooled fit's and each driver's (up to driver_resamples_up_to drivers)
    boot = [("pooled", None, fit_ids)]
    if len(groups["drivers"]) <= s.driver_resamples_up_to:
        boot += [("drivers", d, ids) for d, ids in groups["drivers"].items()]
    # a resample is a multiset of runs: each distinct one is fitted once and counted as often as it was drawn
    picks, distinct = [], {}
    for kind, name, ids in boot:
        for i in range(s.resamples):
            pick = tuple(sorted(ids[j] for j in _resample(len(ids), s.seed, i)))
            if pick not in distinct:
                distinct[pick] = len(jobs) + len(distinct)
            picks.append((kind, name, distinct[pick]))
    jobs += [([traces[r] for r in pick], s, start, 1, s.resample_nfev, s.resample_tol) for pick in distinct]
    done = _run(jobs, s, "spacing groups")

    out = {"pooled": _entry(pooled, fit_ids, s)}
    for kind in list(groups) + ["held_out"]:
        out[kind] = {}
    for (kind, name, ids), r in zip(todo, done):
        out[kind][name] = _entry(r, ids, s)
    samples = {}
    for kind, name, job in picks:
        samples.setdefault((kind, name), []).append((job, done[job]["model"]))
    for (kind, name), got in samples.items():
        entry = out["pooled"] if kind == "pooled" else out[kind][name]
        entry["interval"] = interval([m for _, m in got], s.level)
        entry["resamples"] = len(got)
        entry["distinct_resamples"] = len({p for p, _ in got})
    lodo = out["leave_one_driver_out"]
    if any(len(h) > 1 for h in held.values()):
        out["leave_one_driver_out"] = {d: {**lodo["+".join(h)], "held_out": h} for d, h in held.items()}
    out["split"] = {r: str(split[r]) for r in sorted(traces)}
    out["driver"] = {r: str(driver[r]) for r in sorted(traces)}
    return out


def _entry(r, ids, s):
    return {"model": r["model"], "at_bound": at_bounds(r["model"], s.bounds, names=s.free), "runs": list(ids),
            "objective_rmse": r["objective_rmse"], "starts": r["starts"]}


def held_out_scores(runs, fits, velocity_only, s):
    """Per run: free-run velocity and gap RMSE of each model, with ``seen``: whether it was fitted to the run.

    ``velocity_only`` is ``{"eq11": HumanTF, "fitted_tf": HumanTF}``; the spacing models are
    the pooled fit, the driver's own ``subset`` runs' fit and the leave-one-driver-out fit.
    """
    traces = {r: GapTrace.from_frame(g) for r, g in runs.groupby("run_id")}
    out = {}
    for r in sorted(traces):
        d = fits["driver"][r]
        models = {name: (HumanModel(tf), False) for name, tf in velocity_only.items()}
        for name, fit in (("spacing_pooled", fits["pooled"]), ("spacing_driver", fits["held_out"].get(d)),
                          ("spacing_lodo", fits["leave_one_driver_out"].get(d))):
            if fit is not None:
                models[name] = (HumanModel.from_dict(fit["model"], s.form), r in fit["runs"])
        out[r] = {"driver": d, "split": fits["split"][r],
                  **{name: {**scores(m, [traces[r]], s.dt, s.pade_order)[0], "seen": seen}
                     for name, (m, seen) in models.items()}}
    return out


def summary(per_run, split):
    """Mean free-run velocity and gap RMSE of each model over the runs of ``split``.

    ``seen``: how many of those runs the model was fitted to (0 for a held-out score).
    """
    out = {}
    rows = [v for v in per_run.values() if v["split"] == split]
    names = sorted({k for v in rows for k in v if k not in ("driver", "split")})
    for name in names:
        got = [v[name] for v in rows if name in v]
        out[name] = {"runs": len(got), "seen": sum(g["seen"] for g in got),
                     "velocity_rmse": float(np.mean([g["velocity_rmse"] for g in got])),
                     "gap_rmse": float(np.mean([g["gap_rmse"] for g in got]))}
    return out
