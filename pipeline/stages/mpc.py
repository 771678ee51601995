"""Stage ``mpc@<scenario>-<controller>``: one closed-loop evaluation (paper Sec. 4).

Writes ``reports/mpc/<scenario>_<controller>.json`` (metrics), the trajectory
``reports/mpc/<scenario>_<controller>.csv`` (a DVC plot) and the Fig. 4-7 style
figure ``reports/figures/mpc/<scenario>_<controller>.png``.
"""


import numpy as np
import pandas as pd

from pipeline import config, plots
from pipeline.atomic import Staged
from pipeline.errors import PipelineError
from pipeline.gp.portable import PortableGP
from pipeline.mpc.closed_loop import Plant, initial_positions, metrics, run
from pipeline.mpc.controller import Controller, Settings
from pipeline.stages.discretise import load_arx


def settings(params, **overrides):
    """:class:`Settings` from the ``mpc`` params section."""
    p = config.section(params, "mpc")
    kw = dict(T=params["sample_time"], N=p["N"], Q1=p["Q1"], Q2=p["Q2"], R=p["R"], acc_min=p["acc"][0],
              acc_max=p["acc"][1], v_min=p["v"][0], v_max=p["v"][1], p_def=p["p_def"], delta=p["delta"],
              delta_ext=p["delta_ext"], n_av=p["n_av"], slack_l1=p["slack"]["l1"], slack_l2=p["slack"]["l2"],
              variance=p["variance"], solver=p["solver"]["name"], max_iter=p["solver"]["max_iter"],
              sqp_max_iter=p["solver"]["sqp_max_iter"], qpsol=p["solver"]["qpsol"],
              tol=p["solver"]["tol"])
    kw.update(overrides)
    return Settings(**kw)


def load_gp(variant):
    path = config.GP_MODELS / variant
    if not (path / "portable.npz").exists():
        raise PipelineError(f"{path}: no exported GP; run `dvc repro train_gp@{variant}` first")
    return PortableGP.load(path)


def segments_of(params, scenario):
    scen = config.section(params, "mpc", "scenarios")
    if scenario not in scen:
        raise PipelineError(f"params.yaml: mpc.scenarios has no scenario {scenario!r} (has {', '.join(scen)})")
    return scen[scenario]


def make_plant(params, s, plant_gp):
    """The eq. (12)-(13) plant at the paper's initial conditions (``mpc.initial_spacing``)."""
    p_av, p_h = initial_positions(s.n_av, config.section(params, "mpc", "initial_spacing"))
    return Plant(arx=load_arx(params), gp=plant_gp, T=s.T, p_av=p_av, p_h=p_h)


def simulate(params, scenario, controller_kind, s=None, plant_gp=None, controller_gp=None):
    """Run one closed loop with the params' settings; return ``(record, metrics, plant_gp)``."""
    p = config.section(params, "mpc")
    s = s or settings(params)
    arx = load_arx(params)
    cgp = controller_gp if controller_gp is not None else (load_gp(p["controller_gp"]) if controller_kind == "gp" else None)
    pgp = plant_gp if plant_gp is not None else load_gp(p["plant_gp"])
    ctrl = Controller(controller_kind, s, arx=arx, gp=cgp)
    rec = run(ctrl, make_plant(params, s, pgp), segments_of(params, scenario), p["duration"], s.T, s.N)
    return rec, metrics(rec, exclude_start=p["exclude_start"]), pgp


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
    rec, m, pgp = simulate(params, scenario, controller)
    p = config.section(params, "mpc")
    m.update({"scenario": scenario, "controller": controller, "segments": segments_of(params, scenario),
              "plant_gp": p["plant_gp"], "controller_gp": p["controller_gp"] if controller == "gp" else None,
              "variance": p["variance"] if controller == "gp" else None,
              "hv_model": config.section(params, "hv_model", "arx_source")})
    traj = trajectory_frame(rec, pgp.noise)
    name = f"{scenario}_{controller}"
    with Staged() as out:
        out.json(config.MPC_RUNS / f"{name}.json", m)
        traj.to_csv(out.path(config.MPC_RUNS / f"{name}.csv"), index=False, float_format="%.6g")
        plots.save(plots.platoon(traj, title=f"{scenario}: {controller} MPC", delta=p["delta"]),
                   out.path(config.FIGURES / "mpc" / f"{name}.png"))
    return m
