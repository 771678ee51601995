"""Stages ``montecarlo`` and ``montecarlo_sweep``: safety measured over seeded stochastic rollouts.

``montecarlo``: for each scenario x plant x controller of the ``montecarlo``
params, ``rollouts`` closed loops against a stochastic HV
(:mod:`pipeline.mpc.montecarlo`), in a joblib pool; writes
``reports/metrics/montecarlo.json`` (metrics with 95% intervals, wall time,
rollouts per second), ``reports/montecarlo/rollouts.csv`` (one row per
rollout), ``reports/montecarlo/gaps.npz`` (every gap trace) and the figures in
``reports/figures/montecarlo/``, and logs one MLflow run.

``montecarlo_sweep``: GP-MPC over ``sweep.p_def`` on one scenario and plant,
beside the nominal and CSM points of ``montecarlo``: the safety-efficiency
trade-off (``reports/metrics/montecarlo_sweep.json``, ``tradeoff.png``).

Plants (``montecarlo.plants``): ``own`` is the controller's ARX with the
``mpc.plant_gp`` GP; ``fitted_tf`` and ``leave_one_driver_out`` come from
``plant_models``.  Under ``leave_one_driver_out`` rollout ``i`` is driver
``i mod n_drivers``, and every controller gets that fold's models (the TF and GP
of the other drivers; CSM uses no HV model).
"""

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
from joblib import Parallel, delayed

from pipeline import config, plots, tracking
from pipeline.atomic import Staged
from pipeline.errors import PipelineError
from pipeline.gp.portable import PortableGP
from pipeline.hv.arx import ARX
from pipeline.mpc.controller import Controller
from pipeline.mpc.montecarlo import rollout, rollout_rng, summarise
from pipeline.progress import progress
from pipeline.stages.discretise import load_arx
from pipeline.stages.mpc import segments_of, settings
from pipeline.stages.plant_models import PLANTS

MODELS_KINDS = ("own", "leave_one_driver_out", "fitted_tf")

# per-process caches: a worker loads each GP and builds each controller once
_GPS, _CONTROLLERS = {}, {}


@dataclasses.dataclass(frozen=True)
class HVModel:
    """Where a worker finds an HV model: eq. (3) coefficients and a GP directory (or none)."""

    name: str
    c: tuple
    b: tuple
    gp_dir: str = None

    def arx(self):
        return ARX(c=np.array(self.c), b=np.array(self.b))

    def gp(self):
        if self.gp_dir is None:
            return None
        if self.gp_dir not in _GPS:
            _GPS[self.gp_dir] = PortableGP.load(self.gp_dir)
        return _GPS[self.gp_dir]


@dataclasses.dataclass(frozen=True)
class Task:
    """A chunk of rollouts of one scenario x plant x controller (x fold): everything a worker needs."""

    scenario: str
    plant: str
    controller: str
    settings: object
    controller_model: HVModel
    plant_model: HVModel
    segments: tuple
    duration: float
    spacing: float
    exclude_start: float
    correlation: float
    include_noise: bool
    seed: int
    indices: tuple
    fold: str = None


def run_task(task):
    """Run a task's rollouts; ``[(index, summary, gap), ...]``.  Same numbers in any process."""
    key = (task.controller, task.settings, task.controller_model)
    if key not in _CONTROLLERS:
        m = task.controller_model
        _CONTROLLERS[key] = Controller(task.controller, task.settings, arx=m.arx(),
                                       gp=m.gp() if task.controller == "gp" else None)
    ctrl = _CONTROLLERS[key]
    plant_arx, plant_gp = task.plant_model.arx(), task.plant_model.gp()
    out = []
    for i in task.indices:
        rng = rollout_rng(task.seed, task.scenario, task.plant, i)
        summary, gap = rollout(ctrl, plant_arx, plant_gp, task.settings, [list(s) for s in task.segments],
                               task.duration, task.spacing, rng, task.correlation, task.include_noise,
                               task.exclude_start)
        out.append((i, summary, gap.astype(np.float32)))
    return out


def _model(name, arx_dict, gp_dir):
    return HVModel(name, tuple(map(float, arx_dict["c"])), tuple(map(float, arx_dict["b"])),
                   None if gp_dir is None else str(Path(gp_dir).resolve()))


def _stored(name):
    d = PLANTS / name
    if not (d / "arx.json").exists():
        raise PipelineError(f"{d}: missing plant model; run `dvc repro plant_models` first")
    return _model(name, json.loads((d / "arx.json").read_text()), d)


def plant_folds(params, plant):
    """``[(fold, controller_model, plant_model)]`` of one plant definition."""
    mpc = config.section(params, "mpc")
    arx = load_arx(params).to_dict()
    own_ctrl = _model("own", arx, config.GP_MODELS / mpc["controller_gp"])
    kind = plant["model"]
    if kind == "own":
        return [(None, own_ctrl, _model("own", arx, config.GP_MODELS / mpc["plant_gp"]))]
    if kind == "fitted_tf":
        return [(None, own_ctrl, _stored("fitted_tf"))]
    if kind == "leave_one_driver_out":
        drivers = json.loads((PLANTS / "summary.json").read_text())["drivers"]
        if len(drivers) < 2:
            raise PipelineError("montecarlo: leave_one_driver_out needs two drivers or more; the dataset has "
                                f"{len(drivers)} (remove the plant from montecarlo.plants)")
        return [(d, _stored(f"lodo/{d}/controller"), _stored(f"lodo/{d}/plant")) for d in drivers]
    raise PipelineError(f"params.yaml: montecarlo plant model {kind!r}; use one of {', '.join(MODELS_KINDS)}")


def correlation_of(plant):
    rho = plant.get("correlation", 0.0)
    if rho == "estimated":
        rho = json.loads((PLANTS / "noise.json").read_text())["estimated"]
    rho = float(rho)
    if not -1.0 < rho < 1.0:
        raise PipelineError(f"params.yaml: montecarlo plant correlation {rho}; needs -1 < rho < 1")
    return rho


def make_tasks(params, scenario, plant_name, controller, rollouts, p_def=None):
    mc = config.section(params, "montecarlo")
    mpc = config.section(params, "mpc")
    if plant_name not in mc["plants"]:
        raise PipelineError(f"params.yaml: montecarlo has no plant {plant_name!r} (has {', '.join(mc['plants'])})")
    plant = mc["plants"][plant_name]
    s = settings(params) if p_def is None else settings(params, p_def=float(p_def))
    folds = plant_folds(params, plant)
    tasks = []
    for f, (fold, cm, pm) in enumerate(folds):
        idx = [i for i in range(rollouts) if i % len(folds) == f]
        for start in range(0, len(idx), mc["chunk"]):
            tasks.append(Task(scenario, plant_name, controller, s, cm, pm,
                              tuple(tuple(x) for x in segments_of(params, scenario)), float(mpc["duration"]),
                              float(mpc["initial_spacing"]), float(mpc["exclude_start"]), correlation_of(plant),
                              bool(mc["include_noise"]), int(params["seed"]), tuple(idx[start:start + mc["chunk"]]), fold))
    return tasks


def execute(tasks, workers, backend="loky", desc="rollouts"):
    """Run tasks in a joblib pool (or in this process for one worker); ``{task_number: results}`` and seconds."""
    total = sum(len(t.indices) for t in tasks)
    t0 = time.perf_counter()
    results = {}
    with progress(total=total, desc=desc, unit="rollout") as bar:
        if workers == 1:
            for n, t in enumerate(tasks):
                results[n] = run_task(t)
                bar.update(len(t.indices))
        else:
            if backend == "dask":
                _connect_dask()
            numbered = Parallel(n_jobs=workers, backend=backend, return_as="generator_unordered")(
                delayed(_numbered)(n, t) for n, t in enumerate(tasks))
            for n, res in numbered:
                results[n] = res
                bar.update(len(res))
    return results, time.perf_counter() - t0


def _numbered(n, task):
    return n, run_task(task)


def _connect_dask():
    import os

    try:
        from dask.distributed import Client
    except ImportError:
        raise PipelineError("montecarlo.backend: dask needs `pip install 'dask[distributed]'` and a scheduler "
                            "(DASK_SCHEDULER_ADDRESS); or use backend: loky") from None
    Client(os.environ.get("DASK_SCHEDULER_ADDRESS"))


def collect(tasks, results):
    """Rows (one per rollout, ordered) and gap traces per configuration."""
    rows, gaps = [], {}
    for n, t in enumerate(tasks):
        for i, summary, gap in results[n]:
            rows.append({"scenario": t.scenario, "plant": t.plant, "controller": t.controller,
                         "p_def": t.settings.p_def, "rollout": i, "fold": t.fold, **summary})
            gaps.setdefault((t.scenario, t.plant, t.controller, t.settings.p_def), {})[i] = gap
    frame = pd.DataFrame(rows).sort_values(["scenario", "plant", "controller", "p_def", "rollout"], ignore_index=True)
    return frame, {k: np.stack([v[i] for i in sorted(v)]) for k, v in gaps.items()}


def summarise_group(g, mc, seed):
    """:func:`summarise` of one configuration's rows of the :func:`collect` frame."""
    rows = g.drop(columns=["scenario", "plant", "controller", "p_def", "rollout", "fold"]).to_dict("records")
    return summarise(rows, float(g.p_def.iloc[0]), mc["confidence"], mc["bootstrap_resamples"], seed)


def summaries(frame, mc, seed):
    out = {}
    for (scenario, plant, controller, _), g in frame.groupby(["scenario", "plant", "controller", "p_def"], sort=True):
        out.setdefault(scenario, {}).setdefault(plant, {})[controller] = summarise_group(g, mc, seed)
    return out


def main(params):
    mc = config.section(params, "montecarlo")
    tasks = [t for scenario in mc["scenarios"] for plant in mc["plants"] for controller in mc["controllers"]
             for t in make_tasks(params, scenario, plant, controller, mc["rollouts"])]
    results, seconds = execute(tasks, mc["workers"], mc["backend"])
    frame, gaps = collect(tasks, results)
    n = len(frame)
    metrics = {"results": summaries(frame, mc, params["seed"]), "rollouts_total": n, "wall_seconds": seconds,
               "rollouts_per_second": n / seconds, "workers": mc["workers"], "backend": mc["backend"],
               "correlation": {p: correlation_of(d) for p, d in mc["plants"].items()},
               "delta": config.section(params, "mpc", "delta"), "p_def": config.section(params, "mpc", "p_def"),
               "ci_method": "proportions: Clopper-Pearson; others: percentile bootstrap over rollouts"}
    fig_dir = config.FIGURES / "montecarlo"
    figures = []
    delta = metrics["delta"]
    t = np.arange(next(iter(gaps.values())).shape[1]) * params["sample_time"]
    with Staged() as out:
        frame.to_csv(out.path(config.MONTECARLO / "rollouts.csv"), index=False, float_format="%.6g")
        with open(out.path(config.MONTECARLO / "gaps.npz"), "wb") as f:
            np.savez_compressed(f, **{"/".join(map(str, k)): v for k, v in gaps.items()})
        for scenario in mc["scenarios"]:
            sub = frame[frame.scenario == scenario]
            path = fig_dir / f"min_gap_{scenario}.png"
            plots.save(plots.min_gap_histograms(sub, mc["plants"], mc["controllers"], delta,
                                                title=f"{scenario}: minimum HV-AV gap after the first "
                                                      f"{config.section(params, 'mpc', 'exclude_start')} s"),
                       out.path(path))
            figures.append(path)
            for plant in mc["plants"]:
                traces = {c: gaps[(scenario, plant, c, metrics["p_def"])] for c in mc["controllers"]}
                path = fig_dir / f"gap_fan_{scenario}_{plant}.png"
                plots.save(plots.gap_fan(t, traces, delta, title=f"{scenario}, plant {plant}: HV-AV gap"), out.path(path))
                figures.append(path)
        out.json(config.MONTECARLO_METRICS, metrics)
    flat = {f"{s}.{p}.{c}.{k}": (v["value"] if isinstance(v, dict) else v)
            for s, ps in metrics["results"].items() for p, cs in ps.items() for c, m in cs.items()
            for k, v in m.items() if k not in ("p_def", "confidence")}
    tracking.log_run(experiment="closed-loop-montecarlo", run_name="montecarlo",
                     params={**mc, "mpc.p_def": metrics["p_def"], "dataset": config.section(params, "data", "dataset")},
                     metrics={**flat, "rollouts_per_second": metrics["rollouts_per_second"],
                              "wall_seconds": seconds}, artifacts=[config.MONTECARLO_METRICS, *figures],
                     tags={"stage": "montecarlo"})
    return metrics


def main_sweep(params):
    mc = config.section(params, "montecarlo")
    sw = mc["sweep"]
    scenario, plant = sw["scenario"], sw["plant"]
    main_metrics = json.loads(config.MONTECARLO_METRICS.read_text())["results"]
    try:
        others = {c: main_metrics[scenario][plant][c] for c in ("nominal", "csm") if c in mc["controllers"]}
    except KeyError:
        raise PipelineError(f"{config.MONTECARLO_METRICS}: no {scenario}/{plant} results; montecarlo.sweep must "
                            "name a scenario and plant of montecarlo.scenarios / montecarlo.plants") from None
    tasks = [t for p_def in sw["p_def"] for t in make_tasks(params, scenario, plant, "gp", sw["rollouts"], p_def)]
    results, seconds = execute(tasks, mc["workers"], mc["backend"], desc="p_def sweep")
    frame, _ = collect(tasks, results)
    gp = {f"{p_def:g}": summarise_group(g, mc, params["seed"]) for p_def, g in frame.groupby("p_def", sort=True)}
    metrics = {"scenario": scenario, "plant": plant, "rollouts": sw["rollouts"], "gp": gp, "others": others,
               "wall_seconds": seconds, "rollouts_per_second": len(frame) / seconds}
    path = config.FIGURES / "montecarlo_sweep" / "tradeoff.png"
    with Staged() as out:
        plots.save(plots.tradeoff(gp, others, title=f"{scenario}, plant {plant}: safety vs efficiency"), out.path(path))
        out.json(config.MONTECARLO_SWEEP_METRICS, metrics)
    return metrics
