"""The controller's own ARX filter: the HV's eq. (3) states computed from the last AV's velocity alone.

The ARX part of the HV model (eq. 3, the plant's eq. 13) runs open loop on the
velocity of the vehicle ahead, which is an AV: the controller knows that velocity
and can run the same recursion itself, from rest, rather than be told the plant's
internal states.  With ``prediction_start: arx`` the horizon's HV prediction
(21d) starts from these states; with ``measured`` from the HV velocities a sensor
measures (the published code's convention).  For the controller's own plant the
filter reproduces the plant's ARX states exactly (the same recursion on the same
inputs).

A controller whose prediction includes the human's spacing response (:mod:`pipeline.hv.spacing`)
also measures the spacing error ``e_k = p^{N_a}_k - p^H_k - g_0 - h v~_k`` at every step (the gap
and the HV's actual velocity, as the human sees them) and keeps the last ones
(:class:`SpacingHistory`); its ARX filter then runs eq. (3) with that exogenous input, which
reproduces the states of a plant that answers the gap with the same model.
"""

import numpy as np
from numba import njit

from pipeline.hv.arx import compiled, recursion
from pipeline.hv.spacing import error as spacing_error

arx_recursion, _spacing_error, _ = compiled()   # the one recursion of eq. (3) and the spacing error, compiled


class ARXObserver:
    """``B`` copies of the eq. (3) recursion driven by the measured last-AV velocities.

    Examples
    --------
    >>> from pipeline.hv.arx import ARX
    >>> obs = ARXObserver(ARX(c=(-0.5, 0.0, 0.0, 0.0), b=(0.5, 0.0, 0.0, 0.0)))
    >>> obs.reset(1)
    >>> float(obs.update(np.zeros((1, 4)))[0, 0]), float(obs.update(np.array([[2.0, 0, 0, 0]]))[0, 0])
    (0.0, 1.0)
    """

    def __init__(self, arx, spacing=None):
        self.arx, self.spacing = arx, spacing
        self.reset(1)

    def reset(self, batch):
        self.states = np.zeros((int(batch), 5))

    def update(self, vl_hist, e_past=None):
        """Advance to the current step given ``vl_hist`` (B, 4) = ``v^{N_a}_{k-1..k-4}`` (and, with a
        spacing model, ``e_past`` (B, 4) = ``e_{k-1..k-4}``); the states ``v^H_k, ..., v^H_{k-4}`` (B, 5).
        Call once per step, from the first step of a rollout on."""
        h = self.states
        if len(h) == 1:   # one rollout (the mpc stage, the benchmark): the same recursion on floats, ten times faster
            vh, vl = h[0, :4].tolist(), vl_hist[0].tolist()
            e = None if self.spacing is None else e_past[0].tolist()
        else:
            vh = [h[:, 0], h[:, 1], h[:, 2], h[:, 3]]
            vl = [vl_hist[:, 0], vl_hist[:, 1], vl_hist[:, 2], vl_hist[:, 3]]
            e = None if self.spacing is None else [e_past[:, 0], e_past[:, 1], e_past[:, 2], e_past[:, 3]]
        if self.spacing is None:
            new = self.arx.step(vh, vl)
        else:
            new = recursion(self.arx.c, self.arx.b, vh, vl, self.spacing.s, e)
        states = np.empty_like(h)
        states[:, 0] = new
        states[:, 1:] = h[:, :4]
        self.states = states
        return states


class SpacingHistory:
    """The spacing errors ``e_k, ..., e_{k-4}`` a controller measured, ``B`` rollouts (zeros before the first step).

    ``spacing`` has ``g0`` and ``h`` (:class:`pipeline.hv.spacing.DiscreteHuman`).
    """

    def __init__(self, spacing):
        self.spacing = spacing
        self.reset(1)

    def reset(self, batch):
        self.e = np.zeros((int(batch), 5))

    def update(self, m):
        """Measure ``e_k`` from ``m`` (the gap to the last AV and the HV's measured velocity); the history (B, 5)."""
        sp = self.spacing
        e_now = spacing_error(m.p_av[:, -1] - m.p_h, m.measured[:, 0], sp.g0, sp.h)
        self.e = np.column_stack([e_now, self.e[:, :4]])
        return self.e


class PredictionStart:
    """Where a controller's horizon starts (21d): :class:`ARXObserver` states or the measured velocities,
    plus the measured spacing errors for a prediction that answers the gap.

    Parameters
    ----------
    arx : ARX or None
        The controller's eq. (3) model (``None``: CSM, nothing to track).
    own_states : bool
        ``prediction_start == "arx"``.
    spacing : DiscreteHuman, optional
    """

    def __init__(self, arx, own_states, spacing=None):
        self.spacing = spacing if arx is not None else None
        self.arx = arx
        self.observer = ARXObserver(arx, self.spacing) if arx is not None and own_states else None
        self.history = SpacingHistory(self.spacing) if self.spacing is not None else None

    def reset(self, batch):
        for part in (self.observer, self.history):
            if part is not None:
                part.reset(batch)

    def prepare(self, m):
        """The measurements as the prediction uses them (:class:`Measurements`); call once per step."""
        e = self.history.update(m) if self.history is not None else None
        if self.observer is not None:
            m = m.with_vh(self.observer.update(m.vl_hist, None if e is None else e[:, 1:]), measured=m.vh_hist)
        if e is not None:
            m = m.with_spacing(e)
        return m

    def one_step(self, vh, vl, e=None):
        """One step of eq. (3) from measured velocities: ``vh`` (..., 5) = ``v^H_k..v^H_{k-4}``, ``vl`` (..., 4),
        and with a spacing model ``e`` (..., 5) = ``e_k..e_{k-4}``: the model's ``v^H_k``."""
        vh_past = [vh[..., 1], vh[..., 2], vh[..., 3], vh[..., 4]]
        vl_past = [vl[..., 0], vl[..., 1], vl[..., 2], vl[..., 3]]
        if self.spacing is None:
            return self.arx.step(vh_past, vl_past)
        return recursion(self.arx.c, self.arx.b, vh_past, vl_past, self.spacing.s,
                         [e[..., 1], e[..., 2], e[..., 3], e[..., 4]])


@njit(cache=True)
def prepare_vectors(vector, n_av, e, states, c, b, s, g0, h, spacing, observer):
    """:meth:`PredictionStart.prepare` on the measurement vectors (B, nm): ``(vector, measured, e, states)``, the
    prediction's measurement vectors (the observer's states for ``vh_hist``, then the spacing errors and a 1), the
    measured HV velocities, the spacing-error history and the observer's states (:class:`SpacingHistory`,
    :class:`ARXObserver`), each rollout's arithmetic that of those classes."""
    B, nm = vector.shape
    vh0 = 2 * n_av + 1                 # vh_hist, then vl_hist (pipeline.mpc.measurement.Measurements)
    e_new = np.empty((B, 5))
    if spacing:
        for r in range(B):
            e_new[r, 0] = _spacing_error(vector[r, 2 * n_av - 1] - vector[r, 2 * n_av], vector[r, vh0], g0, h)
            for i in range(4):
                e_new[r, i + 1] = e[r, i]
    out = np.empty((B, nm + (6 if spacing else 0)))
    out[:, :nm] = vector
    measured = vector[:, vh0:vh0 + 5].copy()
    new_states = np.empty((B, 5))
    if observer:
        for r in range(B):
            vh = (states[r, 0], states[r, 1], states[r, 2], states[r, 3])
            vl = (vector[r, vh0 + 5], vector[r, vh0 + 6], vector[r, vh0 + 7], vector[r, vh0 + 8])
            if spacing:
                ep = (e_new[r, 1], e_new[r, 2], e_new[r, 3], e_new[r, 4])
                v = arx_recursion(c, b, vh, vl, s, ep)
            else:
                v = arx_recursion(c, b, vh, vl)
            new_states[r, 0] = v
            for i in range(4):
                new_states[r, i + 1] = states[r, i]
            for i in range(5):
                out[r, vh0 + i] = new_states[r, i]
    if spacing:
        for r in range(B):
            for i in range(5):
                out[r, nm + i] = e_new[r, i]
            out[r, nm + 5] = 1.0
    return out, measured, e_new, new_states
