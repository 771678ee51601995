"""The plant of the closed loop: the AVs by eq. (12), the HV by eq. (13), a batch of rollouts in lockstep.

One engine runs every closed loop of the study (the ``mpc`` runs, the Monte
Carlo, the sweeps and the benchmarks): :func:`run` advances a :class:`Plant`
of ``B`` rollouts one step at a time together, the controller solving the
``B`` steps in one call (:class:`pipeline.mpc.qp.QPController`, or the CasADi
reference :class:`pipeline.mpc.nlp.Controller`, see :func:`make_controller`),
so the plant GP, the linearisations and the QP data are evaluated as batches.
A single closed loop is the batch of one (:func:`run_one`).

Plant HV, eq. (13) as written: the ARX recursion (eq. 3) runs on its own
velocity states, driven by the last AV; the GP mean, evaluated at the previous
ARX state, is added to give the HV's actual velocity, clamped at zero; the
position integrates that velocity.  It is the model of the MPC's horizon
(21d)-(21e) with the plant's GP (the exact one by default).  The ARX history
must not be fed the compensated velocity: with ``1 + sum(c) ~ 1e-4`` that loop
integrates the GP's bias (see :mod:`pipeline.gp.evaluate`).  Histories start at zero.

A HV that answers the gap (``spacing``, the Monte-Carlo gap plants): the ARX recursion also
takes the spacing input of :mod:`pipeline.hv.spacing`, computed from the *actual* gap to the
last AV and the actual velocity, so that a deviation which closes the gap is answered by the
human's own dynamics; the GP and the draws are added as above.

A car-following human (``follower``, the Monte-Carlo plant of a calibrated IDM, Gipps or OVM,
:mod:`pipeline.hv.carfollowing`) replaces eq. (3): its acceleration at the actual gap, velocity and
last-AV velocity, integrated as the plant integrates every vehicle (explicit Euler at ``T``):
``v^H_{k+1} = v~_k + T a(p_last_AV - p_H, v~_k, v^{N_a}_k)``, clamped at zero as eq. (13a) clamps.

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
those of the published simulation script (``pipeline/mpc/engine.py``
options ``av_delay=1, gp_input="measured", position_update="new"``;
``../shared/reference/README.md``): the HV's ARX driven by the last AV's
velocity one step later, the GP fed the HV's actual velocity, and the HV
position integrated with the new velocity.  What the controller measures is
always the sensor's view: the HV's actual velocities, never the plant's ARX
states (a controller that wants them runs its own filter, :mod:`pipeline.mpc.observer`).
"""

from dataclasses import dataclass

import numpy as np

from pipeline.hv.arx import recursion
from pipeline.hv.carfollowing import accelerations
from pipeline.hv.spacing import error as spacing_error
from pipeline.mpc.measurement import Measurements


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
    spacing : object with ``s``, ``g0``, ``h``, optional
        The HV answers the gap (:class:`pipeline.hv.spacing.DiscreteHuman`): eq. (3)'s recursion
        takes the exogenous input ``sum s_i e_{k-i}``, ``e_k = p_last_AV - p_H - g0 - h v~_k``,
        the actual gap and velocity (a sensor's view: what the human sees).  ``None``: eq. (13).
    variance : bool
        Compute the GP's latent variance at every step (``var``).  A plant without ``rngs`` uses only
        the GP's mean; ``False`` there skips the variance (``var`` is NaN), for a caller that does not
        read it (the exact GP's variance is a triangular solve with all its points per step).
    follower : IDM, Gipps or OVM, optional
        A car-following model in place of eq. (3) (see the module doc); ``arx`` is then not used.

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
                 include_noise=True, options=PlantOptions(), spacing=None, variance=True,
                 follower=None):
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
        self.spacing = spacing
        self.follower = follower
        self.e_hist = np.zeros((B, 4))          # spacing errors e_{k-1}, ..., e_{k-4}
        self.rngs, self.correlation, self.include_noise = rngs, float(correlation), include_noise
        self.variance = bool(variance) or rngs is not None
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
            a = np.column_stack([v_in, self.vl_hist[:, o.av_delay]])
            if self.variance:   # rowwise: a rollout's numbers do not depend on the other rollouts of the batch
                mean, var = self.gp.predict(a, rowwise=True)
            else:               # the mean alone: the same expression as predict's
                mean, var = self.gp.mean(a), np.full(self.batch, np.nan)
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
        if self.follower is not None:
            vh_next = self.vh_actual + self.T * accelerations(self.follower, self.p_av[:, -1] - self.p_h,
                                                              self.vh_actual, vl_now)
        elif self.spacing is None:
            vh_next = self.arx.step([h[:, 0], h[:, 1], h[:, 2], h[:, 3]], drive)
        else:
            sp, e = self.spacing, self.e_hist
            e_now = spacing_error(self.p_av[:, -1] - self.p_h, self.vh_actual, sp.g0, sp.h)
            e_past = [e_now, e[:, 0], e[:, 1], e[:, 2]] if o.av_delay == 0 else [e[:, 0], e[:, 1], e[:, 2], e[:, 3]]
            vh_next = recursion(self.arx.c, self.arx.b, [h[:, 0], h[:, 1], h[:, 2], h[:, 3]], drive, sp.s, e_past)
            self.e_hist = np.column_stack([e_now, e[:, :3]])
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
