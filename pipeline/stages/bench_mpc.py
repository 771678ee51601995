"""Command/stage ``bench-mpc``: wall time of the controller call -> reports/metrics/bench_mpc.json.

One closed loop per controller (``mpc.bench.scenario``, the ``mpc`` stage's plant)
with the QP engine (``solver: qp``), keeping each step's measurement and plan.
The controller call is then timed on those recorded steps in order, from a
reset controller, ``repeats`` times, the controllers' passes alternating (the
per-step median over repeats is what the statistics summarise; the call inside the closed loop, where the plant's
exact GP shares the caches, is reported too).  On the same recorded states
the CasADi IPOPT controller is solved from the same plan and its first
control compared with the QP engine's (largest and median difference).

The Monte Carlo's variants of the GP-MPC (the ``mpc.variants`` in ``montecarlo.controllers``: ``gp_ar1``,
``gp_ar1_tail``, ``gp_ar1_gap``, each with its own models) are timed the same way on their own closed loops
against the same plant.

References, timed in the same run: the CasADi ``sqp`` and ``ipopt`` paths of
the GP-MPC (closed loops), the GP-MPC with the variance in the decision
variables (``variance: symbolic``), the published code's formulation
(:mod:`pipeline.bench.matlab_style`, rebuilt and cold-started every step, at
``reference_steps`` recorded steps) and, when the optional ``do-mpc`` package is
installed, the nominal problem in do-mpc (:mod:`pipeline.bench.dompc`).  All of them are the controllers
of eq. (21)-(22) as printed (profile ``printed``), whatever ``mpc.profile`` selects.
"""

import platform
import time
from dataclasses import replace

import numpy as np

from pipeline.bench.matlab_style import ReferenceController
from pipeline.common import config
from pipeline.common.atomic import write_json
from pipeline.common.progress import progress
from pipeline.mpc.engine import make_controller, run_one
from pipeline.mpc.measurement import Measurements
from pipeline.mpc.plant import Plant
from pipeline.gp.portable import PortableGP
from pipeline.montecarlo.plants import gap_controller
from pipeline.study.artifacts import load_gp
from pipeline.study.control import ClosedLoop

PROFILE = "printed"   # the benchmark times the controllers of eq. (21)-(22) as printed, whatever mpc.profile says
TARGETS = {"gp_median_ms": 0.1, "gp_p99_ms": 0.5, "nominal_median_ms": 0.05, "csm_median_ms": 0.05,
           "control_difference_median": 1e-4}


def _summary(seconds):
    ms = 1e3 * np.asarray(seconds)
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
            "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max()), "mean_ms": float(ms.mean()),
            "steps": int(len(ms))}


def replay_times(loops, repeats):
    """Per-step wall time (s) of each controller's ``solve`` on its recorded measurements, in order, from a reset
    controller: ``loops`` maps a name to ``(controller, measurements)``; ``{name: (steps,)}``, the median over
    ``repeats`` passes.  The controllers' passes alternate (pass r of every controller before pass r + 1 of any),
    so a slow spell of a shared machine falls on one or two passes of each controller, which the median drops,
    rather than on every pass of one."""
    # as the plant gave them: a controller that measures spacing errors appends its own
    batches = {name: [Measurements.stack([replace(m, e_hist=None)]) for m in ms] for name, (_, ms) in loops.items()}
    times = {name: np.empty((repeats, len(b))) for name, b in batches.items()}
    for r in range(repeats):
        for name, (ctrl, _) in loops.items():
            ctrl.reset(1)
            for k, m in enumerate(batches[name]):
                t0 = time.perf_counter()
                ctrl.solve(m)
                times[name][r, k] = time.perf_counter() - t0
    return {name: np.median(t, axis=0) for name, t in times.items()}


def small_op_us(repeats=3, n=20_000):
    """Median wall time (us) of a small numpy operation (a (1, 40) minus a (40,) array), ``n`` in a row: the
    machine's speed for what most of a QP-engine call is (small numpy operations and compiled calls around
    DAQP), recorded beside the timings.  On a shared machine it moves with them, where a pure-Python loop's
    time does not (docs/benchmarks.md, "Measured once")."""
    a, b = np.ones((1, 40)), np.ones(40)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            a - b
        times.append((time.perf_counter() - t0) / n)
    return 1e6 * float(np.median(times))


def control_differences(kind, cl, rec, arx, gp):
    """Largest and median |first control - IPOPT's| over the recorded states (IPOPT from the same plan)."""
    ref = make_controller(kind, cl.settings(kind=kind, profile=PROFILE, solver="ipopt"), arx=arx, gp=gp)
    diffs = []
    for m, plan, acc in progress(list(zip(rec["measurements"], rec["plans"], rec["acc"])), desc=f"ipopt {kind}",
                                 unit="step"):
        x, _ = ref.solve_from(m, plan)
        diffs.append(float(np.max(np.abs(x[np.arange(len(acc)) * ref.s.N] - acc))))
    return {"max_abs_control_difference_to_ipopt": float(np.max(diffs)),
            "median_abs_control_difference_to_ipopt": float(np.median(diffs))}


def main(params):
    p = config.section(params, "mpc")
    b = p["bench"]
    scenario = b["scenario"]
    cl = ClosedLoop.from_params(params)
    segments = cl.segments(scenario)
    arx = cl.arx()
    sparse, plant_gp = load_gp(cl.controller_gp), load_gp(cl.plant_gp)
    out = {"scenario": scenario, "N": p["N"], "n_av": p["n_av"], "repeats": b["repeats"],
           "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine()},
           "controllers": {}}

    def closed_loop(kind, keep=False, model=None, **overrides):
        s = cl.settings(kind=kind, profile=PROFILE, **overrides)
        t0 = time.perf_counter()
        if model is None:
            ctrl = make_controller(kind, s, arx=arx, gp=sparse if kind == "gp" else None)
        else:   # a Monte-Carlo variant's own models (pipeline.montecarlo.plants.HVModel)
            ctrl = make_controller(kind, s, arx=model.arx(), gp=PortableGP.load(model.gp_dir), spacing=model.spacing())
        build = time.perf_counter() - t0
        p_av, p_h = cl.initial_state(s.n_av)
        rec = run_one(ctrl, Plant(arx, plant_gp, s.T, p_av, p_h, options=cl.plant_options(PROFILE)), segments,
                      cl.duration, s.T, s.N, keep)
        outcome = {"build_s": build, "solver": s.solver, "variance": s.variance if kind == "gp" else None,
                   "iterations_median": float(np.median(rec["iterations"])),
                   "iterations_max": int(np.max(rec["iterations"])), "ipopt_fallbacks": int(rec["fallback"].sum()),
                   "final_position_av": [round(float(x), 4) for x in rec["final"]["p_av"]],
                   "final_position_hv": round(float(rec["final"]["p_h"]), 4)}
        return ctrl, rec, outcome

    recorded, loops, outcomes = {}, {}, {}
    for kind in ("gp", "nominal", "csm"):
        ctrl, recorded[kind], outcomes[kind] = closed_loop(kind, keep=True, solver="qp")
        loops[kind] = (ctrl, recorded[kind]["measurements"])
    # the Monte Carlo's other controllers (mpc.variants named in montecarlo.controllers), on the same plant
    variants = [v for v in config.section(params, "montecarlo", "controllers") if v in p.get("variants", {})]
    for name in variants:
        kind, overrides = cl.variant(name)
        model = gap_controller(None) if overrides.pop("spacing_prediction", False) else None
        ctrl, recorded[name], outcomes[name] = closed_loop(kind, keep=True, model=model, solver="qp", **overrides)
        loops[name] = (ctrl, recorded[name]["measurements"])
    before = small_op_us()
    replays = replay_times(loops, b["repeats"])
    out["machine"]["small_numpy_op_us"] = {"before": before, "after": small_op_us(),
                                           "what": "a (1, 40) minus a (40,) numpy array, median of 3 x 20,000, "
                                                   "around the replays"}
    for name in loops:
        rec = recorded[name]
        out["controllers"][name] = {**_summary(replays[name]), **outcomes[name], "in_loop": _summary(rec["solve_s"])}
        if name in ("gp", "nominal", "csm"):
            out["controllers"][name].update(control_differences(name, cl, rec, arx, sparse))
    for name, kind, overrides in (("gp_sqp", "gp", {"solver": "sqp"}), ("gp_ipopt", "gp", {"solver": "ipopt"}),
                                  ("gp_symbolic_variance", "gp", {"solver": "sqp", "variance": "symbolic"}),
                                  ("nominal_ipopt", "nominal", {"solver": "ipopt"})):
        _, rec, outcome = closed_loop(kind, **overrides)
        out["controllers"][name] = {**_summary(rec["solve_s"]), **outcome}
    # the published code's formulation, on recorded GP-MPC states
    ref = ReferenceController(cl.settings(kind="gp", profile=PROFILE, solver="ipopt"), arx, sparse)
    gp_rec = recorded["gp"]
    idx = np.unique(np.linspace(0, len(gp_rec["measurements"]) - 1, b["reference_steps"]).astype(int))
    times, diffs = [], []
    for k in progress(idx, desc="bench reference", unit="step"):
        t0 = time.perf_counter()
        acc, _ = ref.solve(gp_rec["measurements"][k])
        times.append(time.perf_counter() - t0)
        diffs.append(float(np.max(np.abs(acc - gp_rec["acc"][k]))))
    out["controllers"]["reference_callback_fd_lbfgs_rebuild"] = {
        **_summary(times), "max_abs_control_difference_to_gp": float(np.max(diffs)),
        "median_abs_control_difference_to_gp": float(np.median(diffs))}
    out["do_mpc"] = _do_mpc(cl, arx, segments, recorded["nominal"])
    c = out["controllers"]
    gp_med = c["gp"]["median_ms"]
    out["ratios"] = {"reference_over_gp": c["reference_callback_fd_lbfgs_rebuild"]["median_ms"] / gp_med,
                     "gp_sqp_over_gp": c["gp_sqp"]["median_ms"] / gp_med,
                     "gp_ipopt_over_gp": c["gp_ipopt"]["median_ms"] / gp_med,
                     "nominal_ipopt_over_nominal": c["nominal_ipopt"]["median_ms"] / c["nominal"]["median_ms"]}
    if out["do_mpc"].get("median_ms"):
        out["ratios"]["do_mpc_over_nominal"] = out["do_mpc"]["median_ms"] / c["nominal"]["median_ms"]
    out["speedup_gp_vs_reference_median"] = out["ratios"]["reference_over_gp"]
    out["targets"] = {**TARGETS,
                      "gp_median_met": gp_med <= TARGETS["gp_median_ms"],
                      "gp_p99_met": c["gp"]["p99_ms"] <= TARGETS["gp_p99_ms"],
                      "nominal_median_met": c["nominal"]["median_ms"] <= TARGETS["nominal_median_ms"],
                      "csm_median_met": c["csm"]["median_ms"] <= TARGETS["csm_median_ms"],
                      "control_difference_met": all(c[k]["median_abs_control_difference_to_ipopt"]
                                                    <= TARGETS["control_difference_median"] for k in ("gp", "nominal", "csm")),
                      "every_gp_controller": ["gp"] + variants,
                      "every_gp_controller_median_met": all(c[k]["median_ms"] <= TARGETS["gp_median_ms"]
                                                            for k in ["gp"] + variants),
                      "every_gp_controller_p99_met": all(c[k]["p99_ms"] <= TARGETS["gp_p99_ms"] for k in ["gp"] + variants)}
    write_json(config.BENCH_MPC, out)
    print(f"bench-mpc: controller call median (p99) gp {gp_med:.3f} ({c['gp']['p99_ms']:.3f}) ms, nominal "
          f"{c['nominal']['median_ms']:.3f} ms, csm {c['csm']['median_ms']:.3f} ms; reference "
          f"{c['reference_callback_fd_lbfgs_rebuild']['median_ms']:.1f} ms ({out['ratios']['reference_over_gp']:.0f}x); "
          f"median |control - IPOPT| gp {c['gp']['median_abs_control_difference_to_ipopt']:.1e}")
    return out


def _do_mpc(cl, arx, segments, nominal_rec):
    """The nominal problem in do-mpc (optional dependency), timed on the nominal closed loop's recorded states."""
    try:
        from pipeline.bench.dompc import DoMPCNominal
    except ImportError as exc:
        return {"measured": False, "why": f"do-mpc is not installed ({exc.name}): pip install do-mpc"}
    ctrl = DoMPCNominal(cl.settings(kind="nominal", profile=PROFILE, solver="ipopt"), arx)
    times, diffs = [], []
    for m, acc in progress(list(zip(nominal_rec["measurements"], nominal_rec["acc"])), desc="bench do-mpc", unit="step"):
        t0 = time.perf_counter()
        u = ctrl.solve(m)
        times.append(time.perf_counter() - t0)
        diffs.append(float(np.max(np.abs(u - acc))))
    return {"measured": True, **_summary(times), "max_abs_control_difference_to_nominal": float(np.max(diffs)),
            "median_abs_control_difference_to_nominal": float(np.median(diffs))}
