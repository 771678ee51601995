"""The closed-loop study's typed settings, read from params once, at the stage's edge.

A stage calls :meth:`ClosedLoop.from_params` (the ``mpc`` section, ``sample_time`` and
``hv_model.arx_source``) and passes the result down; nothing below the stages reads the
params file.  :meth:`ClosedLoop.settings` is a controller's
:class:`~pipeline.mpc.settings.Settings` under a profile, :meth:`ClosedLoop.variant` a named
controller of ``mpc.variants``, :meth:`ClosedLoop.plant_options` the plant's conventions,
:meth:`ClosedLoop.segments` and :meth:`ClosedLoop.initial_state` a scenario's lead
reference and start.  The Monte-Carlo settings built on it are
:class:`pipeline.montecarlo.settings.MonteCarlo`.
"""

import json
from dataclasses import dataclass, replace

from pipeline.common import config
from pipeline.common.errors import PipelineError
from pipeline.mpc.plant import PlantOptions, initial_positions
from pipeline.mpc.settings import KINDS, Settings
from pipeline.study.artifacts import PLANTS, load_arx

PROFILE_KEYS = ("controllers", "plant")


@dataclass(frozen=True)
class ClosedLoop:
    """The ``mpc`` params section (with ``sample_time`` and ``hv_model.arx_source``) as typed settings.

    Attributes
    ----------
    base : Settings
        The section's controller settings (paper Sec. 4.1), before a profile or a variant.
    profile : str
        ``mpc.profile``: the conventions used where a caller names none.
    profiles, variants, scenarios : Mapping
        ``mpc.profiles``, ``mpc.variants`` (named controllers), ``mpc.scenarios`` (lead references).
    duration, initial_spacing, exclude_start : float
        Seconds of a closed loop, the start's spacing (m), the seconds the minimum gaps skip.
    controller_gp, plant_gp : str
        The GP variants inside the GP-MPC and in the simulated HV (eq. 13), as params name them: ``auto``
        is resolved where a GP is loaded (:func:`pipeline.study.artifacts.load_gp`, ``resolve_gp``), so a
        stage that loads none never needs ``gp_metrics``' choice.
    arx_source : str
        ``hv_model.arx_source``: which ARX (eq. 3) the controllers and the plant use.
    """

    base: Settings
    profile: str
    profiles: object
    variants: object
    scenarios: object
    duration: float
    initial_spacing: float
    exclude_start: float
    controller_gp: str
    plant_gp: str
    arx_source: str

    @classmethod
    def from_params(cls, params):
        """Read the section once; a missing key is a one-line :class:`PipelineError` naming it."""
        need = lambda *k: config.section(params, "mpc", *k)   # noqa: E731
        p, solver = need(), need("solver")
        base = dict(T=config.section(params, "sample_time"), N=need("N"), Q1=need("Q1"), Q2=need("Q2"),
                    R=need("R"), acc_min=need("acc")[0], acc_max=need("acc")[1], v_min=need("v")[0],
                    v_max=need("v")[1], p_def=need("p_def"), delta=need("delta"), delta_ext=need("delta_ext"),
                    n_av=need("n_av"), slack_l1=need("slack", "l1"), slack_l2=need("slack", "l2"),
                    variance=need("variance"), solver=solver["name"], max_iter=solver["max_iter"],
                    sqp_max_iter=solver["sqp_max_iter"], qpsol=solver["qpsol"], tol=solver["tol"],
                    qp_max_iter=solver["qp_max_iter"], qp_tol=solver["qp_tol"])
        try:
            base = Settings(**base)
        except (TypeError, ValueError) as exc:
            raise PipelineError(f"params.yaml: mpc: {exc}") from None
        # copies: the settings never share the caller's dicts
        return cls(base=base, profile=p.get("profile", "printed"), profiles=dict(p.get("profiles") or {}),
                   variants=dict(p.get("variants") or {}), scenarios=dict(need("scenarios")),
                   duration=float(need("duration")), initial_spacing=float(need("initial_spacing")),
                   exclude_start=float(need("exclude_start")),
                   controller_gp=need("controller_gp"), plant_gp=need("plant_gp"),
                   arx_source=config.section(params, "hv_model", "arx_source"))

    @property
    def T(self):
        """The sample time (s)."""
        return self.base.T

    @property
    def n_av(self):
        """The number of AVs ahead of the HV (``mpc.n_av``)."""
        return self.base.n_av

    @property
    def steps(self):
        """Sample steps of one closed loop (``duration / T``)."""
        return int(round(self.duration / self.T))

    def arx(self):
        """The ARX model (eq. 3) of ``arx_source`` (:func:`pipeline.study.artifacts.load_arx`)."""
        return load_arx(self.arx_source)

    def profile_of(self, profile=None):
        """``(name, entry)`` of ``mpc.profiles`` named by ``profile`` (default ``mpc.profile``; a dict is the entry), checked."""
        if isinstance(profile, dict):
            return "custom", profile
        name = profile or self.profile
        if name not in self.profiles:
            raise PipelineError(f"params.yaml: mpc.profile = {name!r} is not one of mpc.profiles "
                                f"({', '.join(self.profiles) or 'none defined'})")
        prof = self.profiles[name] or {}
        config.refuse_unknown(prof, PROFILE_KEYS, f"mpc.profiles.{name}")
        return name, prof

    def settings(self, kind=None, profile=None, **overrides):
        """:class:`Settings` of controller ``kind``: the section, then the profile's ``controllers.all`` and
        ``controllers.<kind>`` entries, then ``overrides``."""
        kw = {}
        name, prof = self.profile_of(profile)
        ctrl = prof.get("controllers", {}) or {}
        kw.update(ctrl.get("all", {}) or {})
        if kind is not None:
            kw.update(ctrl.get(kind, {}) or {})
        kw.update(overrides)
        try:
            return replace(self.base, **kw)
        except (TypeError, ValueError) as exc:
            raise PipelineError(f"params.yaml: mpc (profile {name}): {exc}") from None

    def variant(self, name, fold=None, residuals=None):
        """``(kind, overrides)`` of a controller name: a kind (nominal, gp, csm) or an entry of ``mpc.variants``.

        A variant's ``residual_rho: estimated`` is the AR(1) coefficient of the controller's own residual model
        (``models/plants/residuals.json``): pooled, or, for the leave-one-driver-out fold of ``fold``, the fit on
        the other drivers' runs only; for a variant with ``spacing_prediction`` (kept in the overrides: it names
        the controller's model, not a setting) the residuals of its spacing model's GP (``gap``).  ``residuals``:
        another document of that form instead of the file (the car_following stage's controllers').
        """
        if name in KINDS:
            return name, {}
        if name not in self.variants:
            raise PipelineError(f"params.yaml: controller {name!r} is neither a kind ({', '.join(KINDS)}) nor an "
                                f"entry of mpc.variants ({', '.join(self.variants) or 'none'})")
        v = dict(self.variants[name])
        kind = v.pop("kind", None)
        if kind not in KINDS:
            raise PipelineError(f"params.yaml: mpc.variants.{name}.kind = {kind!r}; use one of {', '.join(KINDS)}")
        if v.get("residual_rho") == "estimated":
            path = PLANTS / "residuals.json"
            if residuals is None and not path.exists():
                raise PipelineError(f"{path}: missing; run `dvc repro plant_models` (mpc.variants.{name} estimates "
                                    "its rho)")
            res = json.loads(path.read_text()) if residuals is None else residuals
            if v.get("spacing_prediction"):
                if "gap" not in res:
                    raise PipelineError(f"{path}: no residual model of a gap-predicting controller (mpc.variants."
                                        f"{name}); run `dvc repro plant_models` with a gap plant in montecarlo.plants")
                res = res["gap"]
            fit = res["lodo"].get(fold) if fold is not None else res.get("pooled")
            if fit is None:
                raise PipelineError(f"{path}: no residual model of the fold {fold!r}")
            v["residual_rho"] = float(fit["rho"])
        return kind, v

    def plant_options(self, profile=None):
        """:class:`PlantOptions` of the profile (``mpc.profile`` or ``profile``): eq. (13) unless it says otherwise."""
        name, prof = self.profile_of(profile)
        try:
            return PlantOptions(**(prof.get("plant", {}) or {}))
        except (TypeError, ValueError) as exc:
            raise PipelineError(f"params.yaml: mpc.profiles.{name}.plant: {exc}") from None

    def segments(self, scenario):
        """The lead reference ``[[t_start, speed], ...]`` of ``mpc.scenarios.<scenario>``."""
        if scenario not in self.scenarios:
            raise PipelineError(f"params.yaml: mpc.scenarios has no scenario {scenario!r} "
                                f"(has {', '.join(self.scenarios)})")
        return self.scenarios[scenario]

    def initial_state(self, n_av=None):
        """AV positions and the HV position at the start (``mpc.initial_spacing``)."""
        return initial_positions(n_av or self.n_av, self.initial_spacing)
