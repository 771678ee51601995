"""Stage ``mpc@<scenario>-<controller>``: one closed-loop evaluation (paper Sec. 4).

Writes ``reports/mpc/<scenario>_<controller>.json`` (metrics), the trajectory
``reports/mpc/<scenario>_<controller>.csv`` (a DVC plot) and the Fig. 4-7 style
figure ``reports/figures/mpc/<scenario>_<controller>.png``.
"""


import numpy as np
import pandas as pd

from pipeline.common import config
from pipeline.report import figures as plots
from pipeline.study.artifacts import load_gp, resolve_gp
from pipeline.common.atomic import Staged
from pipeline.mpc.engine import make_controller, run_one
from pipeline.mpc.loop_metrics import metrics
from pipeline.mpc.plant import Plant
from pipeline.study.control import ClosedLoop


def simulate(cl, scenario, controller_kind, s=None, plant_gp=None, controller_gp=None):
    """Run one closed loop under ``cl`` (:class:`ClosedLoop`); return ``(record, metrics, plant_gp)``."""
    s = s or cl.settings(kind=controller_kind)
    arx = cl.arx()
    cgp = controller_gp if controller_gp is not None else (load_gp(cl.controller_gp) if controller_kind == "gp" else None)
    pgp = plant_gp if plant_gp is not None else load_gp(cl.plant_gp)
    ctrl = make_controller(controller_kind, s, arx=arx, gp=cgp)
    p_av, p_h = cl.initial_state(s.n_av)
    rec = run_one(ctrl, Plant(arx, pgp, s.T, p_av, p_h, options=cl.plant_options()), cl.segments(scenario),
                  cl.duration, s.T, s.N)
    return rec, metrics(rec, exclude_start=cl.exclude_start), pgp


def trajectory_frame(rec, noise):
    cols = {"time": rec["t"], "v_ref": rec["v_ref"]}
    for n in range(rec["n_av"]):
        cols[f"v_av{n + 1}"] = rec["v_av"][:, n]
        cols[f"p_av{n + 1}"] = rec["p_av"][:, n]
        cols[f"acc_av{n + 1}"] = rec["acc"][:, n]
    cols["v_hv"] = rec["vh"]
    cols["v_hv_2sigma"] = 2.0 * np.sqrt(rec["var"] + noise)
    cols["p_hv"] = rec["ph"]
    cols["gap_hv_av"] = rec["p_av"][:, -1] - rec["ph"]
    for n in range(1, rec["n_av"]):
        cols[f"gap_av{n}_av{n + 1}"] = rec["p_av"][:, n - 1] - rec["p_av"][:, n]
    cols["slack"] = rec["slack_sum"]
    cols["solve_ms"] = 1e3 * rec["solve_s"]
    cols["iterations"] = rec["iterations"]
    return pd.DataFrame(cols)


def main(params, scenario, controller):
    cl = ClosedLoop.from_params(params)
    rec, m, pgp = simulate(cl, scenario, controller)
    m.update({"scenario": scenario, "controller": controller, "segments": cl.segments(scenario),
              "plant_gp": resolve_gp(cl.plant_gp, "mpc.plant_gp"),
              "controller_gp": resolve_gp(cl.controller_gp) if controller == "gp" else None,
              "variance": cl.base.variance if controller == "gp" else None, "solver": cl.base.solver,
              "profile": cl.profile, "hv_model": cl.arx_source})
    traj = trajectory_frame(rec, pgp.noise)
    name = f"{scenario}_{controller}"
    with Staged() as out:
        out.json(config.MPC_RUNS / f"{name}.json", m)
        traj.to_csv(out.path(config.MPC_RUNS / f"{name}.csv"), index=False, float_format="%.6g")
        plots.save(plots.platoon(traj, title=f"{scenario}: {controller} MPC", delta=cl.base.delta),
                   out.path(config.FIGURES / "mpc" / f"{name}.png"))
    return m
