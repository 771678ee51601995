"""The closed-loop engine: a controller against a :class:`~pipeline.mpc.plant.Plant`, many rollouts in lockstep.

One engine runs every closed loop of the study (the ``mpc`` runs, the Monte
Carlo, the sweeps and the benchmarks): :func:`run` advances a :class:`~pipeline.mpc.plant.Plant`
of ``B`` rollouts one step at a time together, the controller solving the
``B`` steps in one call (:class:`pipeline.mpc.qp.QPController`, or the CasADi
reference :class:`pipeline.mpc.nlp.Controller`, see :func:`make_controller`),
so the plant GP, the linearisations and the QP data are evaluated as batches.
A single closed loop is the batch of one (:func:`run_one`).

The plant (eq. 12-13, the stochastic HV) is :mod:`pipeline.mpc.plant`; what a loop achieved is :mod:`pipeline.mpc.loop_metrics`.
"""


import time

import numpy as np

from pipeline.mpc.scenario import reference_speed









def make_controller(kind, settings, arx=None, gp=None, spacing=None):
    """The controller that ``settings.solver`` names: the QP engine (``qp``) or the CasADi reference.

    ``spacing`` (a :class:`pipeline.hv.spacing.DiscreteHuman` whose ARX is ``arx``): the prediction's
    human answers the gap."""
    if settings.solver == "qp":
        from pipeline.mpc.qp import QPController

        return QPController(kind, settings, arx=arx, gp=gp, spacing=spacing)
    from pipeline.mpc.nlp import Controller

    return Controller(kind, settings, arx=arx, gp=gp, spacing=spacing)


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






