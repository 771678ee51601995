"""Closed-loop simulation of the platoon: AVs by eq. (12), the HV by eq. (13).

Plant HV, eq. (13) as written: the ARX recursion (eq. 3) runs on its own
velocity states, driven by the last AV; the GP mean, evaluated at the previous
ARX state, is added to give the HV's actual velocity, clamped at zero; the
position integrates that velocity.  It is the model of the MPC's horizon
(21d)-(21e) with the plant's GP (the exact one by default).  The ARX history
must not be fed the compensated velocity: with ``1 + sum(c) ~ 1e-4`` that loop
integrates the GP's bias (see :mod:`pipeline.gp.evaluate`).  Histories start at zero.

Stochastic HV (the Monte-Carlo plants): given a random generator the plant adds
to the GP mean a draw of the GP's predictive distribution at the same state,
``sqrt(Sigma + sigma^2) z_k`` (latent variance plus the observation noise, or
the latent variance alone), with standard normal ``z_k`` that are independent
(``correlation = 0``) or a stationary AR(1) sequence
``z_k = rho z_{k-1} + sqrt(1 - rho^2) e_k`` (temporally correlated human
deviations).  Without a generator, or with zero variance, the plant is the
deterministic eq. (13).
"""

import time
from dataclasses import dataclass, field

import numpy as np

from pipeline.mpc.controller import Measurement
from pipeline.mpc.scenario import reference_speed


@dataclass
class Plant:
    """Mixed-platoon plant: ``n_av`` AVs (eq. 12) and one HV (eq. 13).

    HV states are the ARX velocity ``v^H`` (eq. 3 on its own history, driven by
    the last AV) and the position ``p^H``; the HV's actual velocity is the
    GP-compensated ``v~_k = max(0, v^H_k + mu(v^H_{k-1}, v^{N_a}_{k-1}))`` (13a),
    and ``p^H_{k+1} = p^H_k + T v~_k`` (13b).  The controller measures the states.
    """

    arx: object
    gp: object            # PortableGP or None (ARX only)
    T: float
    p_av: np.ndarray
    p_h: float
    v_av: np.ndarray = None
    vh_hist: list = field(default_factory=lambda: [0.0] * 5)   # v^H_k, ..., v^H_{k-4}
    vl_hist: list = field(default_factory=lambda: [0.0] * 4)   # v^{N_a}_{k-1}, ..., v^{N_a}_{k-4}
    vh_actual: float = 0.0   # v~_k
    var: float = 0.0         # GP latent variance behind v~_k
    rng: object = None       # numpy Generator: draw the HV's deviation from the GP predictive (see module doc)
    correlation: float = 0.0 # AR(1) coefficient rho of the standardised draws
    include_noise: bool = True
    z: float = None          # last standardised draw

    def __post_init__(self):
        self.p_av = np.asarray(self.p_av, dtype=float).copy()
        self.v_av = np.zeros_like(self.p_av) if self.v_av is None else np.asarray(self.v_av, dtype=float).copy()
        self._compensate()

    def _compensate(self):
        corr, var = 0.0, 0.0
        if self.gp is not None:
            m, v = self.gp.predict([[self.vh_hist[1], self.vl_hist[0]]])
            corr, var = float(m[0]), float(v[0])
            if self.rng is not None:
                e = float(self.rng.standard_normal())
                rho = self.correlation
                self.z = e if self.z is None else rho * self.z + np.sqrt(1.0 - rho * rho) * e
                corr += np.sqrt(var + (self.gp.noise if self.include_noise else 0.0)) * self.z
        self.vh_actual = max(0.0, self.vh_hist[0] + corr)
        self.var = var

    def measure(self, v_ref):
        return Measurement(v_av=self.v_av.copy(), p_av=self.p_av.copy(), p_h=self.p_h,
                           vh_hist=np.array(self.vh_hist), vl_hist=np.array(self.vl_hist),
                           v_ref=np.asarray(v_ref, dtype=float))

    def step(self, acc):
        """Advance one sample with AV accelerations ``acc``."""
        vl_k = float(self.v_av[-1])
        vl_past = [vl_k, *self.vl_hist[:3]]
        vh_next = self.arx.step(self.vh_hist[:4], vl_past)
        self.p_h = self.p_h + self.T * self.vh_actual
        self.p_av = self.p_av + self.T * self.v_av
        self.v_av = self.v_av + self.T * np.asarray(acc, dtype=float)
        self.vh_hist = [vh_next, *self.vh_hist[:4]]
        self.vl_hist = vl_past
        self._compensate()


def initial_positions(n_av, spacing):
    """AV1 at 0, each next vehicle ``spacing`` behind (paper: 0, -20, HV -40)."""
    return -spacing * np.arange(n_av, dtype=float), -spacing * n_av


def run(controller, plant, segments, duration, T, N, keep_measurements=False):
    """Run one closed loop; return the per-step record (dict of arrays).

    With ``keep_measurements`` the record also holds each step's :class:`Measurement`
    under ``"measurements"`` (the benchmark re-solves them with another formulation).
    """
    steps = int(round(duration / T))
    n_av = len(plant.p_av)
    controller.reset()   # no warm start carried over from an earlier run
    rec = {k: [] for k in ("t", "v_ref", "vh", "ph", "var", "solve_s", "iterations", "slack_sum", "slack_max", "success",
                           "margin", "fallback")}
    rec.update({"v_av": [], "p_av": [], "acc": [], "status": []})
    measurements = []
    for k in range(steps):
        t = k * T
        ref = float(reference_speed(segments, t))
        m = plant.measure(np.full(N, ref))
        if keep_measurements:
            measurements.append(m)
        t0 = time.perf_counter()
        acc, info = controller.solve(m)
        rec["solve_s"].append(time.perf_counter() - t0)
        for key, val in (("t", t), ("v_ref", ref), ("vh", plant.vh_actual), ("ph", plant.p_h), ("var", plant.var),
                         ("iterations", info["iterations"]), ("slack_sum", info["slack_sum"]),
                         ("slack_max", info["slack_max"]), ("success", info["success"]), ("margin", info["margin_1"]),
                         ("fallback", info["fallback"])):
            rec[key].append(val)
        rec["status"].append(info["status"])
        rec["v_av"].append(plant.v_av.copy())
        rec["p_av"].append(plant.p_av.copy())
        rec["acc"].append(acc)
        plant.step(acc)
    # final state at t = duration
    rec["final"] = {"p_av": plant.p_av.tolist(), "p_h": plant.p_h}
    out = {k: np.asarray(v) for k, v in rec.items() if k not in ("final", "status")}
    out["status"] = rec["status"]
    out["final"] = rec["final"]
    out["n_av"] = n_av
    if keep_measurements:
        out["measurements"] = measurements
    return out


def metrics(rec, exclude_start=5.0):
    """Safety, efficiency and solver figures of one closed-loop record."""
    t = rec["t"]
    gap_hv = rec["p_av"][:, -1] - rec["ph"]
    late = t >= exclude_start
    out = {
        "final_position_av": [round(float(x), 4) for x in rec["final"]["p_av"]],
        "final_position_hv": round(float(rec["final"]["p_h"]), 4),
        "min_gap_hv_av_after_5s": float(gap_hv[late].min()),
        "min_gap_hv_av": float(gap_hv.min()),
    }
    if rec["n_av"] > 1:
        gaps = rec["p_av"][:, :-1] - rec["p_av"][:, 1:]
        out["min_gap_av_av"] = float(gaps.min())
        out["min_gap_av_av_after_5s"] = float(gaps[late].min())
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
