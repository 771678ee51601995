"""The real drivers as Monte-Carlo plants: each train driver's spacing model at the study's T, and the export's rows.
"""

import numpy as np

from pipeline.hv.spacing import HumanModel, Spacing
from pipeline.hv.tf import HumanTF
from pipeline.study.car_following.band import discrepancy_gp
from pipeline.study.car_following.calibration import simulate
from pipeline.study.car_following.settings import vector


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
