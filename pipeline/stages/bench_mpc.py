"""Command/stage ``bench-mpc``: per-step wall time of the controller call -> reports/metrics/bench_mpc.json.

One closed-loop braking run per controller (``gp`` with the sparse GP, N = 10,
in both variance modes and with IPOPT; ``nominal``; ``csm``), timed around the
full ``Controller.solve`` call, in one process; the final positions of each run
show what the variance mode and the solver change in the outcome.  The reference formulation (the
published code's approach, :mod:`pipeline.mpc.reference`) is timed on the
measurements of the ``gp`` run at ``reference_steps`` evenly spaced steps,
rebuilt and cold-started each time as that code does; its first control is
compared with ours at the same steps.
"""

import platform
import time

import numpy as np

from pipeline import config
from pipeline.atomic import write_json
from pipeline.mpc.closed_loop import run
from pipeline.mpc.controller import Controller
from pipeline.mpc.reference import ReferenceController
from pipeline.progress import progress
from pipeline.stages.discretise import load_arx
from pipeline.stages.mpc import load_gp, make_plant, segments_of, settings


def _summary(seconds):
    ms = 1e3 * np.asarray(seconds)
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)), "max_ms": float(ms.max()),
            "mean_ms": float(ms.mean()), "steps": int(len(ms))}


def main(params):
    p = config.section(params, "mpc")
    scenario = p["bench"]["scenario"]
    arx = load_arx(params)
    sparse, plant_gp = load_gp("sparse"), load_gp(p["plant_gp"])
    out = {"scenario": scenario, "N": p["N"], "n_av": p["n_av"], "machine": {"python": platform.python_version(),
           "processor": platform.processor() or platform.machine()}, "controllers": {}}
    gp_meas = gp_controls = None
    for name, kind, overrides in (("gp", "gp", {}), ("gp_symbolic_variance", "gp", {"variance": "symbolic"}),
                                  ("gp_ipopt", "gp", {"solver": "ipopt"}), ("nominal", "nominal", {}),
                                  ("csm", "csm", {})):
        s = settings(params, **overrides)
        t0 = time.perf_counter()
        ctrl = Controller(kind, s, arx=arx, gp=sparse if kind == "gp" else None)
        build = time.perf_counter() - t0
        rec = run(ctrl, make_plant(params, s, plant_gp), segments_of(params, scenario), p["duration"], s.T, s.N,
                  keep_measurements=(name == "gp"))
        if name == "gp":
            gp_meas, gp_controls = rec["measurements"], rec["acc"]
        outcome = {"final_position_av": [round(float(x), 4) for x in rec["final"]["p_av"]],
                   "final_position_hv": round(float(rec["final"]["p_h"]), 4)}
        out["controllers"][name] = {**_summary(rec["solve_s"]), "build_s": build,
                                    "iterations_median": float(np.median(rec["iterations"])),
                                    "solver": s.solver, "variance": s.variance if kind == "gp" else None, **outcome}
    ref = ReferenceController(settings(params), arx, sparse)
    idx = np.unique(np.linspace(0, len(gp_meas) - 1, p["bench"]["reference_steps"]).astype(int))
    times, diffs = [], []
    for k in progress(idx, desc="bench reference", unit="step"):
        t0 = time.perf_counter()
        acc, _ = ref.solve(gp_meas[k])
        times.append(time.perf_counter() - t0)
        diffs.append(float(np.max(np.abs(acc - gp_controls[k]))))
    out["controllers"]["reference_callback_fd_lbfgs_rebuild"] = {
        **_summary(times), "max_abs_control_difference_to_gp": float(np.max(diffs)),
        "median_abs_control_difference_to_gp": float(np.median(diffs))}
    gp_med = out["controllers"]["gp"]["median_ms"]
    ref_med = out["controllers"]["reference_callback_fd_lbfgs_rebuild"]["median_ms"]
    out["speedup_gp_vs_reference_median"] = ref_med / gp_med
    out["targets"] = {"gp_median_ms_max": 3.0, "speedup_min": 20.0,
                      "gp_median_met": gp_med <= 3.0, "speedup_met": ref_med / gp_med >= 20.0}
    write_json(config.BENCH_MPC, out)
    print(f"bench-mpc: gp median {gp_med:.2f} ms, reference median {ref_med:.1f} ms, ratio {ref_med / gp_med:.0f}x")
    return out
