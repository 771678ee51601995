"""The closed-loop engine: AVs by eq. (12), the HV by eq. (13), many rollouts in lockstep.

One engine runs every closed loop of the study (the ``mpc`` runs, the Monte
Carlo, the sweeps and the benchmarks): :func:`run` advances a :class:`Plant`
of ``B`` rollouts one step at a time together, the controller solving the
``B`` steps in one call (:class:`pipeline.mpc.qp.QPController`, or the CasADi
reference :class:`pipeline.mpc.controller.Controller`, see :func:`make_controller`),
so the plant GP, the linearisations and the QP data are evaluated as batches.
A single closed loop is the batch of one (:func:`run_one`).

Plant HV, eq. (13) as written: the ARX recursion (eq. 3) runs on its own
velocity states, driven by the last AV; the GP mean, evaluated at the previous
ARX state, is added to give the HV's actual velocity, clamped at zero; the
position integrates that velocity.  It is the model of the MPC's horizon
(21d)-(21e) with the plant's GP (the exact one by default).  The ARX history
must not be fed the compensated velocity: with ``1 + sum(c) ~ 1e-4`` that loop
integrates the GP's bias (see :mod:`pipeline.gp.evaluate`).  Histories start at zero.

Stochastic HV (the Monte-Carlo plants): given one random generator per rollout
the plant adds to the GP mean a draw of the GP's predictive distribution at
the same state, ``sqrt(Sigma + sigma^2) z_k`` (latent variance plus the
observation noise, or the latent variance alone), with standard normal ``z_k``
that are independent (``correlation = 0``) or a stationary AR(1) sequence
``z_k = rho z_{k-1} + sqrt(1 - rho^2) e_k`` (temporally correlated human
deviations).  Each rollout's ``e_k`` are the consecutive standard normals of
its own generator, whatever the batch.  Without generators, or with zero
variance, the plant is the deterministic eq. (13).  The Monte-Carlo plants also
bound the HV's actual velocity by the road's speed limit
(``PlantOptions.v_max``, ``montecarlo.hv_speed_limit``): a deviation that
persists for seconds would otherwise let the simulated human drive faster than
any driver in the data and than the AVs may, which no controller can keep ahead of.

:class:`PlantOptions` select conventions other than eq. (13) as printed, e.g.
those of the published simulation script (``pipeline/mpc/closed_loop.py``
options ``av_delay=1, gp_input="measured", position_update="new"``;
``../shared/reference/README.md``): the HV's ARX driven by the last AV's
velocity one step later, the GP fed the HV's actual velocity, and the HV
position integrated with the new velocity.  What the controller measures is
always the sensor's view: the HV's actual velocities, never the plant's ARX
states (a controller that wants them runs its own filter, :mod:`pipeline.mpc.observer`).
"""

from dataclasses import dataclass

import time

import numpy as np

from pipeline.mpc.measurement import Measurements
from pipeline.mpc.scenario import reference_speed

DRAW_BLOCK = 64   # standard normals drawn per rollout at a time (the stream does not depend on it)


@dataclass(frozen=True)
class PlantOptions:
    """Conventions of the plant and of what the controller measures (default: eq. 13 as printed).

    Attributes
    ----------
    av_delay : {0, 1}
        Extra steps by which the HV's ARX and GP see the last AV's velocity: 0, eq. (3)
        (``v^{N_a}_{k}..v^{N_a}_{k-3}`` drive ``v^H_{k+1}``); 1, the published script
        (``v^{N_a}_{k-1}..v^{N_a}_{k-4}``, and the GP's input ``v^{N_a}_{k-1}``).
    gp_input : {"arx", "measured"}
        The HV velocity in the GP's input: the ARX state (eq. 13) or the actual velocity.
    position_update : {"previous", "new"}
        ``p^H_{k+1} = p^H_k + T v~_k`` (eq. 13b, as the AVs) or ``+ T v~_{k+1}`` (the published script).
    v_max : float
        The road's speed limit that the HV obeys: ``v~_k`` is clamped to ``[0, v_max]`` (eq. 13a clamps
        at zero only; default ``inf``).  The ARX states are not clamped (they never see ``v~``).

    The controller is always given what a sensor measures: the AV states, the HV position and the
    HV's actual velocities (how it uses them is ``Settings.prediction_start``).
    """

    av_delay: int = 0
    gp_input: str = "arx"
    position_update: str = "previous"
    v_max: float = np.inf

    def __post_init__(self):
        if not float(self.v_max) > 0.0:
            raise ValueError(f"plant option v_max = {self.v_max!r}; needs a speed limit > 0 (inf: none)")
        for name, allowed in (("av_delay", (0, 1)), ("gp_input", ("arx", "measured")),
                              ("position_update", ("previous", "new"))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"plant option {name} = {getattr(self, name)!r}; use one of {allowed}")


class Plant:
    """``B`` mixed platoons of ``n_av`` AVs (eq. 12) and one HV (eq. 13), advanced together.

    Parameters
    ----------
    arx : ARX
        The HV's eq. (3) model (``None`` only for a plant that is never stepped).
    gp : PortableGP or None
        The HV's discrepancy GP (``None``: ARX only).
    T : float
    p_av : array_like, shape (n_av,) or (B, n_av)
        Initial AV positions (zero velocities unless ``v_av`` is given).
    p_h : float or array_like (B,)
    batch : int, optional
        ``B`` (default: from ``rngs``, else from ``p_av``, else 1).
    rngs : sequence of numpy Generator, optional
        One per rollout: draw the HV's deviation from the GP predictive (see module doc).
    correlation : float
        AR(1) coefficient rho of the standardised draws.
    include_noise : bool
        Draw from the predictive of a measurement (latent + noise) or the latent variance only.
    options : PlantOptions

    Attributes
    ----------
    vh_hist : ndarray (B, 5)
        ARX velocities ``v^H_k, ..., v^H_{k-4}`` (newest first).
    vl_hist : ndarray (B, 4)
        Last-AV velocities ``v^{N_a}_{k-1}, ..., v^{N_a}_{k-4}``.
    vh_actual : ndarray (B,)
        ``v~_k = max(0, v^H_k + mu(v^H_{k-1}, v^{N_a}_{k-1}) [+ draw])`` (13a), at most ``options.v_max``.
    var : ndarray (B,)
        The GP latent variance behind ``v~_k``.
    """

    def __init__(self, arx, gp, T, p_av, p_h, v_av=None, batch=None, rngs=None, correlation=0.0,
                 include_noise=True, options=PlantOptions()):
        p_av = np.asarray(p_av, dtype=float)
        if batch is None:
            batch = len(rngs) if rngs is not None else (p_av.shape[0] if p_av.ndim == 2 else 1)
        B = int(batch)
        if rngs is not None and len(rngs) != B:
            raise ValueError(f"{len(rngs)} random generators for {B} rollouts")
        na = p_av.shape[-1]
        self.arx, self.gp, self.T, self.batch = arx, gp, T, B
        self.p_av = np.broadcast_to(p_av, (B, na)).copy()
        self.v_av = np.zeros((B, na)) if v_av is None else np.broadcast_to(np.asarray(v_av, dtype=float), (B, na)).copy()
        self.p_h = np.broadcast_to(np.asarray(p_h, dtype=float), (B,)).copy()
        self.vh_hist = np.zeros((B, 5))
        self.vl_hist = np.zeros((B, 4))
        self.actual_hist = np.zeros((B, 5))     # v~_k, ..., v~_{k-4}
        self.options = options
        self.rngs, self.correlation, self.include_noise = rngs, float(correlation), include_noise
        self.z = None
        self._draws, self._next = None, DRAW_BLOCK
        self._compensate()

    def _draw(self):
        """The next standard normal of every rollout's stream, shape (B,)."""
        if self._next == DRAW_BLOCK:
            self._draws = np.stack([rng.standard_normal(DRAW_BLOCK) for rng in self.rngs], axis=1)
            self._next = 0
        e = self._draws[self._next]
        self._next += 1
        return e

    def _compensate(self):
        corr, var = 0.0, np.zeros(self.batch)
        if self.gp is not None:
            o = self.options
            v_in = self.vh_hist[:, 1] if o.gp_input == "arx" else self.actual_hist[:, 0]
            mean, var = self.gp.predict(np.column_stack([v_in, self.vl_hist[:, o.av_delay]]))
            corr = mean
            if self.rngs is not None:
                e = self._draw()
                rho = self.correlation
                self.z = e if self.z is None else rho * self.z + np.sqrt(1.0 - rho * rho) * e
                corr = corr + np.sqrt(var + (self.gp.noise if self.include_noise else 0.0)) * self.z
        v = np.maximum(0.0, self.vh_hist[:, 0] + corr)
        self.vh_actual = v if self.options.v_max == np.inf else np.minimum(v, self.options.v_max)
        self.var = var

    def measure(self, v_ref):
        """What the controllers see (copies of the states), with the horizon's reference ``v_ref``."""
        B = self.batch
        ref = np.asarray(v_ref, dtype=float)
        vh = np.column_stack([self.vh_actual, self.actual_hist[:, :4]])    # a sensor measures the actual velocity
        return Measurements(v_av=self.v_av.copy(), p_av=self.p_av.copy(), p_h=self.p_h.copy(),
                            vh_hist=vh.copy(), vl_hist=self.vl_hist.copy(),
                            v_ref=np.broadcast_to(ref, (B, ref.shape[-1])).copy())

    def step(self, acc):
        """Advance one sample with AV accelerations ``acc`` (B, n_av)."""
        o = self.options
        vl_now = self.v_av[:, -1].copy()
        vl_past = [vl_now, self.vl_hist[:, 0], self.vl_hist[:, 1], self.vl_hist[:, 2]]
        drive = vl_past if o.av_delay == 0 else [self.vl_hist[:, 0], self.vl_hist[:, 1], self.vl_hist[:, 2],
                                                 self.vl_hist[:, 3]]
        h = self.vh_hist
        vh_next = self.arx.step([h[:, 0], h[:, 1], h[:, 2], h[:, 3]], drive)
        if o.position_update == "previous":
            self.p_h = self.p_h + self.T * self.vh_actual
        self.p_av = self.p_av + self.T * self.v_av
        self.v_av = self.v_av + self.T * np.asarray(acc, dtype=float)
        self.actual_hist = np.column_stack([self.vh_actual, self.actual_hist[:, :4]])
        self.vh_hist = np.column_stack([vh_next, h[:, :4]])
        self.vl_hist = np.column_stack(vl_past)
        self._compensate()
        if o.position_update == "new":
            self.p_h = self.p_h + self.T * self.vh_actual


def initial_positions(n_av, spacing):
    """AV1 at 0, each next vehicle ``spacing`` behind (paper: 0, -20, HV -40)."""
    return -spacing * np.arange(n_av, dtype=float), -spacing * n_av


def make_controller(kind, settings, arx=None, gp=None):
    """The controller that ``settings.solver`` names: the QP engine (``qp``) or the CasADi reference."""
    if settings.solver == "qp":
        from pipeline.mpc.qp import QPController

        return QPController(kind, settings, arx=arx, gp=gp)
    from pipeline.mpc.controller import Controller

    return Controller(kind, settings, arx=arx, gp=gp)


BATCH_KEYS = ("iterations", "slack_sum", "slack_max", "success", "margin", "fallback", "status")


def run(controller, plant, segments, duration, T, N, keep_measurements=False, keep_predictions=False):
    """Run ``plant.batch`` closed loops in lockstep; the record of every step (dict of arrays).

    Parameters
    ----------
    controller : QPController or Controller
        Reset to ``plant.batch`` rollouts first (no warm start carried over).
    plant : Plant
    segments : list
        The lead reference ``[[t_start, speed], ...]``.
    duration, T : float
    N : int
        Horizon (the reference is held over it).
    keep_measurements : bool
        Also keep each step's :class:`Measurements` as the controller's prediction used
        them, the controller's plan (the warm start it linearised and took the variance
        along) and, for a correlated chance constraint, its margins and shifts, under
        ``"measurements"`` / ``"plans"`` / ``"chances"``.
    keep_predictions : bool
        Also keep the HV position each step predicts at stages 1..N and its standard
        deviation (``controller.predict_hv``) under ``"pred_mu"`` / ``"pred_sd"`` (B, steps, N).

    Returns
    -------
    dict
        ``t``, ``v_ref``, ``solve_s`` (steps,) -- ``solve_s`` is the wall time of the
        controller call for the whole batch; ``vh``, ``ph``, ``var`` (B, steps);
        ``v_av``, ``p_av``, ``acc`` (B, steps, n_av); the controller's per-step
        ``iterations``, ``slack_sum``, ``slack_max``, ``success``, ``margin``,
        ``fallback``, ``status`` (B, steps); ``final`` ``{"p_av": (B, n_av), "p_h": (B,)}``;
        ``n_av``, ``batch``.
    """
    steps = int(round(duration / T))
    B, na = plant.batch, plant.p_av.shape[1]
    controller.reset(B)
    rec = {"t": np.arange(steps) * T, "v_ref": np.empty(steps), "solve_s": np.empty(steps)}
    for k in ("vh", "ph", "var"):
        rec[k] = np.empty((B, steps))
    for k in ("v_av", "p_av", "acc"):
        rec[k] = np.empty((B, steps, na))
    cols = {k: [] for k in BATCH_KEYS}
    measurements, plans, chances, pred = [], [], [], []
    for k in range(steps):
        ref = float(reference_speed(segments, rec["t"][k]))
        m = plant.measure(np.full(N, ref))
        t0 = time.perf_counter()
        acc, info = controller.solve(m)
        rec["solve_s"][k] = time.perf_counter() - t0
        if keep_measurements:   # as the controller's prediction used them (its own ARX states, if it starts there)
            measurements.append(controller.effective)
            plans.append(np.array(controller.plan, copy=True))
            chances.append(None if controller.chance is None else tuple(np.array(c) for c in controller.chance[:2]))
        if keep_predictions:
            pred.append(controller.predict_hv())
        rec["v_ref"][k] = ref
        rec["vh"][:, k], rec["ph"][:, k], rec["var"][:, k] = plant.vh_actual, plant.p_h, plant.var
        rec["v_av"][:, k], rec["p_av"][:, k], rec["acc"][:, k] = plant.v_av, plant.p_av, acc
        info = {**info, "margin": info["margin_1"]}
        for key in BATCH_KEYS:
            cols[key].append(info[key])
        plant.step(acc)
    for key in BATCH_KEYS:
        rec[key] = np.stack(cols[key], axis=1) if steps else np.empty((B, 0))
    rec["final"] = {"p_av": plant.p_av.copy(), "p_h": plant.p_h.copy()}
    rec["n_av"], rec["batch"] = na, B
    if keep_measurements:
        rec["measurements"], rec["plans"], rec["chances"] = measurements, plans, chances
    if keep_predictions:
        rec["pred_mu"] = np.stack([p[0] for p in pred], axis=1)
        rec["pred_sd"] = np.stack([p[1] for p in pred], axis=1)
    return rec


def rollout_of(rec, b=0):
    """Rollout ``b`` of a :func:`run` record: arrays indexed by step (``solve_s``: the batch's call / B)."""
    out = {k: rec[k][b] for k in ("vh", "ph", "var", "v_av", "p_av", "acc", *BATCH_KEYS)}
    out.update({"t": rec["t"], "v_ref": rec["v_ref"], "solve_s": rec["solve_s"] / rec["batch"], "n_av": rec["n_av"],
                "final": {"p_av": rec["final"]["p_av"][b].tolist(), "p_h": float(rec["final"]["p_h"][b])}})
    if "measurements" in rec:
        out["measurements"] = [m.row(b) for m in rec["measurements"]]
        out["plans"] = [p[b] for p in rec["plans"]]
        out["chances"] = [None if c is None else tuple(x[b] for x in c) for c in rec["chances"]]
    for key in ("pred_mu", "pred_sd"):
        if key in rec:
            out[key] = rec[key][b]
    return out


def run_one(controller, plant, segments, duration, T, N, keep_measurements=False, keep_predictions=False):
    """One closed loop (a batch of one): :func:`rollout_of` of :func:`run`."""
    if plant.batch != 1:
        raise ValueError(f"run_one needs a plant of one rollout, got {plant.batch}")
    return rollout_of(run(controller, plant, segments, duration, T, N, keep_measurements, keep_predictions), 0)


def calibration(rec, z, start=0):
    """How the predicted HV positions of a :func:`run` record (``keep_predictions``) met the realised ones.

    For every horizon stage i = 1..N, over the predictions made from step ``start`` on whose realised position
    is known: their number, how many fell inside ``mean +- z sd``, how many beyond ``mean + z sd`` (the HV
    farther ahead than the chance constraint allowed for), and the sum of squared errors (m^2).
    Returns ``(4, N)``.
    """
    mu, sd = rec["pred_mu"], rec["pred_sd"]
    B, steps, N = mu.shape
    ph = np.concatenate([rec["ph"], rec["final"]["p_h"][:, None]], axis=1)     # positions at k = 0..steps
    out = np.zeros((4, N))
    for i in range(N):
        k = np.arange(start, steps - i)            # predictions made at k of the position at k + i + 1
        err = ph[:, k + i + 1] - mu[:, k, i]
        band = z * sd[:, k, i]
        out[:, i] = (err.size, np.sum(np.abs(err) <= band), np.sum(err > band), np.sum(np.ascontiguousarray(err)**2))
    return out


def gaps(rec):
    """HV to last-AV gap (B, steps) and the AV-AV gaps (B, steps, n_av - 1) of a :func:`run` record."""
    p = rec["p_av"]
    return p[..., -1] - rec["ph"], p[..., :-1] - p[..., 1:]


def metrics(rec, exclude_start=5.0):
    """Safety, efficiency and solver figures of one closed loop (:func:`run_one` record)."""
    t = rec["t"]
    gap_hv, gaps_av = gaps(rec)
    late = t >= exclude_start
    out = {
        "final_position_av": [round(float(x), 4) for x in rec["final"]["p_av"]],
        "final_position_hv": round(float(rec["final"]["p_h"]), 4),
        "min_gap_hv_av_after_5s": float(gap_hv[late].min()),
        "min_gap_hv_av": float(gap_hv.min()),
    }
    if rec["n_av"] > 1:
        out["min_gap_av_av"] = float(gaps_av.min())
        out["min_gap_av_av_after_5s"] = float(gaps_av[late].min())
    else:
        out["min_gap_av_av"] = None
        out["min_gap_av_av_after_5s"] = None
    out["collision"] = bool(gap_hv.min() <= 0.0 or (out["min_gap_av_av"] is not None and out["min_gap_av_av"] <= 0.0))
    ms = 1e3 * rec["solve_s"]
    out.update({
        "slack_total": float(rec["slack_sum"].sum()), "slack_max": float(rec["slack_max"].max()),
        "steps_with_slack": int((rec["slack_max"] > 1e-6).sum()),
        "solve_ms_median": float(np.median(ms)), "solve_ms_p95": float(np.percentile(ms, 95)), "solve_ms_max": float(ms.max()),
        "iterations_median": float(np.median(rec["iterations"])), "iterations_max": int(rec["iterations"].max()),
        "solver_failures": int((~rec["success"].astype(bool)).sum()), "ipopt_fallbacks": int(rec["fallback"].sum()),
        "steps": int(len(t)),
    })
    return out
