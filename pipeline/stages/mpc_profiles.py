"""Stage ``mpc_profiles``: Tables 1-3 under three profiles, and where the rest of the distance to the paper comes from.

For each profile of ``mpc_profiles.profiles`` (eq. 21 as printed, the published code's
protocol, the change terms for every controller) every scenario x controller of the
``mpc`` stage is run as that stage runs it; the question "does GP-MPC travel farther
and keep a larger gap than nominal?" is answered per profile and scenario.

The attribution ladder adds the published code's conventions one group at a time:
its cost terms, then its constraint form and tightening units, then its plant and
measurement conventions (the whole ``published_code`` profile); each rung is a
measured row, and what is left between the last rung and the paper's row is the
difference between our GP (and plant GP) and the authors' MATLAB GP.
"""

from pipeline.common import config
from pipeline.study.artifacts import load_gp
from pipeline.common.atomic import write_json
from pipeline.mpc.engine import make_controller, run_one
from pipeline.mpc.loop_metrics import metrics
from pipeline.mpc.plant import Plant
from pipeline.paper import TABLES
from pipeline.study.control import ClosedLoop

COST_KEYS = ("vel_change", "acc_change")
CONSTRAINT_KEYS = ("hard_gaps", "tightening")


def ladder(cl, published="published_code"):
    """``[(rung, description, profile dict)]``: the published profile's groups added one at a time."""
    _, pub = cl.profile_of(published)
    ctrl = pub.get("controllers", {}) or {}

    def only(keys):
        return {"controllers": {k: {f: v for f, v in d.items() if f in keys} for k, d in ctrl.items()}}

    return [("printed", "eq. (21) as printed", {}),
            ("cost", "+ the published cost terms", only(COST_KEYS)),
            ("constraints", "+ its constraint form and tightening units", only(COST_KEYS + CONSTRAINT_KEYS)),
            (published, "+ its plant and measurement conventions (the published_code profile)", pub)]


def row(cl, scenario, controller, profile, arx, gps):
    """One closed loop under ``profile``: ``([AV final positions..., HV final position, min gap], metrics)``."""
    s = cl.settings(kind=controller, profile=profile)
    ctrl = make_controller(controller, s, arx=arx, gp=gps["controller"] if controller == "gp" else None)
    p_av, p_h = cl.initial_state(s.n_av)
    plant = Plant(arx, gps["plant"], s.T, p_av, p_h, options=cl.plant_options(profile), variance=False)   # var unread
    rec = run_one(ctrl, plant, cl.segments(scenario), cl.duration, s.T, s.N)
    m = metrics(rec, exclude_start=cl.exclude_start)
    return m["final_position_av"] + [m["final_position_hv"], round(m["min_gap_hv_av_after_5s"], 4)], m


def compare(ours, paper):
    return None if paper is None else [round(a - b, 3) for a, b in zip(ours, paper)]


def main(params):
    mp = config.section(params, "mpc_profiles")
    mpc = config.section(params, "mpc")
    cl = ClosedLoop.from_params(params)
    arx = cl.arx()
    gps = {"controller": load_gp(cl.controller_gp), "plant": load_gp(cl.plant_gp)}
    out = {"profiles": {}, "ladder": {}, "order": list(mp["profiles"]), "dataset": config.section(params, "data", "dataset"),
           "columns": ["AV1", "AV2", "HV final position", "min HV-AV gap after 5 s"]}
    for profile in mp["profiles"]:
        table, answer = [], {}
        for scenario in mpc["run_scenarios"]:
            rows = {}
            for controller in mpc["controllers"]:
                ours, m = row(cl, scenario, controller, profile, arx, gps)
                paper = TABLES.get(scenario, {}).get(controller)
                rows[controller] = ours
                table.append({"scenario": scenario, "controller": controller, "ours": ours, "paper": paper,
                              "difference": compare(ours, paper), "ipopt_fallbacks": m["ipopt_fallbacks"],
                              "solver_failures": m["solver_failures"], "slack_max": m["slack_max"]})
            if "gp" in rows and "nominal" in rows:
                farther = rows["gp"][0] > rows["nominal"][0]
                larger = rows["gp"][-1] > rows["nominal"][-1]
                answer[scenario] = {"gp_farther": farther, "gp_larger_gap": larger, "both": farther and larger,
                                    "distance_gp_minus_nominal": round(rows["gp"][0] - rows["nominal"][0], 3),
                                    "gap_gp_minus_nominal": round(rows["gp"][-1] - rows["nominal"][-1], 3)}
        out["profiles"][profile] = {"table": table, "gp_vs_nominal": answer,
                                    "definition": cl.profile_of(profile)[1]}
    for scenario in mp["ladder_scenarios"]:
        for controller in mpc["controllers"]:
            rungs, prev = [], None
            paper = TABLES.get(scenario, {}).get(controller)
            for name, text, prof in ladder(cl):
                ours, _ = row(cl, scenario, controller, prof, arx, gps)
                rungs.append({"rung": name, "what": text, "ours": ours, "to_paper": compare(ours, paper),
                              "step": None if prev is None else [round(a - b, 3) for a, b in zip(ours, prev)]})
                prev = ours
            out["ladder"].setdefault(scenario, {})[controller] = {
                "rungs": rungs, "paper": paper,
                "remaining_gp_difference": compare(prev, paper)}
    write_json(config.MPC_PROFILES_METRICS, out)
    for profile, d in out["profiles"].items():
        print(f"mpc_profiles: {profile}: GP-MPC farther and larger gap than nominal: "
              + ", ".join(f"{s} {'yes' if a['both'] else 'no'}" for s, a in d["gp_vs_nominal"].items()))
    return out
