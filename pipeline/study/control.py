"""The closed-loop study's typed settings, built once from params.

Stages wire params to the domain through this module and
:mod:`pipeline.study.artifacts` (and never import each other's helpers):
:func:`mpc_settings` is the controller's :class:`~pipeline.mpc.settings.Settings`
from the ``mpc`` section, :func:`scenario_segments` and :func:`initial_state` the
closed loop's scenario and start, :func:`plant_folds` the Monte-Carlo plants of
the ``montecarlo`` section (:func:`pipeline.montecarlo.tasks.make_tasks` turns them into tasks).
"""

import json

from pipeline.common import config
from pipeline.common.errors import PipelineError
from pipeline.mpc.plant import PlantOptions, initial_positions
from pipeline.mpc.settings import KINDS, Settings
from pipeline.study.artifacts import PLANTS

PROFILE_KEYS = ("controllers", "plant")


def profile_of(params, profile=None):
    """The ``mpc.profiles`` entry named by ``profile`` (default ``mpc.profile``; a dict is the entry itself), checked."""
    if isinstance(profile, dict):
        return "custom", profile
    p = config.section(params, "mpc")
    name = profile or p.get("profile", "printed")
    profiles = p.get("profiles", {})
    if name not in profiles:
        raise PipelineError(f"params.yaml: mpc.profile = {name!r} is not one of mpc.profiles "
                            f"({', '.join(profiles) or 'none defined'})")
    prof = profiles[name] or {}
    unknown = set(prof) - set(PROFILE_KEYS)
    if unknown:
        raise PipelineError(f"params.yaml: mpc.profiles.{name}: unknown keys {', '.join(sorted(unknown))} "
                            f"(use {', '.join(PROFILE_KEYS)})")
    return name, prof


def mpc_settings(params, kind=None, profile=None, **overrides):
    """:class:`Settings` of controller ``kind`` from the ``mpc`` params section (and ``sample_time``).

    The profile (``mpc.profile`` or ``profile``) adds its ``controllers.all`` and ``controllers.<kind>``
    entries; ``overrides`` come last.
    """
    p = config.section(params, "mpc")
    solver = p["solver"]
    kw = dict(T=params["sample_time"], N=p["N"], Q1=p["Q1"], Q2=p["Q2"], R=p["R"], acc_min=p["acc"][0],
              acc_max=p["acc"][1], v_min=p["v"][0], v_max=p["v"][1], p_def=p["p_def"], delta=p["delta"],
              delta_ext=p["delta_ext"], n_av=p["n_av"], slack_l1=p["slack"]["l1"], slack_l2=p["slack"]["l2"],
              variance=p["variance"], solver=solver["name"], max_iter=solver["max_iter"],
              sqp_max_iter=solver["sqp_max_iter"], qpsol=solver["qpsol"], tol=solver["tol"],
              qp_max_iter=solver["qp_max_iter"], qp_tol=solver["qp_tol"])
    name, prof = profile_of(params, profile)
    ctrl = prof.get("controllers", {}) or {}
    kw.update(ctrl.get("all", {}) or {})
    if kind is not None:
        kw.update(ctrl.get(kind, {}) or {})
    kw.update(overrides)
    try:
        return Settings(**kw)
    except (TypeError, ValueError) as exc:
        raise PipelineError(f"params.yaml: mpc (profile {name}): {exc}") from None


def controller_variant(params, name, fold=None):
    """``(kind, overrides)`` of a controller name: a kind (nominal, gp, csm) or an entry of ``mpc.variants``.

    A variant's ``residual_rho: estimated`` is the AR(1) coefficient of the controller's own residual model
    (``models/plants/residuals.json``): pooled, or, for the leave-one-driver-out fold of ``fold``, the fit on
    the other drivers' runs only.
    """
    if name in KINDS:
        return name, {}
    variants = config.section(params, "mpc").get("variants", {}) or {}
    if name not in variants:
        raise PipelineError(f"params.yaml: controller {name!r} is neither a kind ({', '.join(KINDS)}) nor an "
                            f"entry of mpc.variants ({', '.join(variants) or 'none'})")
    v = dict(variants[name])
    kind = v.pop("kind", None)
    if kind not in KINDS:
        raise PipelineError(f"params.yaml: mpc.variants.{name}.kind = {kind!r}; use one of {', '.join(KINDS)}")
    if v.get("residual_rho") == "estimated":
        path = PLANTS / "residuals.json"
        if not path.exists():
            raise PipelineError(f"{path}: missing; run `dvc repro plant_models` (mpc.variants.{name} estimates its rho)")
        res = json.loads(path.read_text())
        fit = res["lodo"].get(fold) if fold is not None else res["pooled"]
        if fit is None:
            raise PipelineError(f"{path}: no residual model of the fold {fold!r}")
        v["residual_rho"] = float(fit["rho"])
    return kind, v




def plant_options(params, profile=None):
    """:class:`PlantOptions` of the profile (``mpc.profile`` or ``profile``): eq. (13) unless it says otherwise."""
    name, prof = profile_of(params, profile)
    try:
        return PlantOptions(**(prof.get("plant", {}) or {}))
    except (TypeError, ValueError) as exc:
        raise PipelineError(f"params.yaml: mpc.profiles.{name}.plant: {exc}") from None




def scenario_segments(params, scenario):
    """The lead reference ``[[t_start, speed], ...]`` of ``mpc.scenarios.<scenario>``."""
    scen = config.section(params, "mpc", "scenarios")
    if scenario not in scen:
        raise PipelineError(f"params.yaml: mpc.scenarios has no scenario {scenario!r} (has {', '.join(scen)})")
    return scen[scenario]


def initial_state(params, n_av=None):
    """AV positions and the HV position at the start (``mpc.initial_spacing``)."""
    p = config.section(params, "mpc")
    return initial_positions(n_av or p["n_av"], p["initial_spacing"])











