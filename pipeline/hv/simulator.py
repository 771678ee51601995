"""A stochastic human-driver simulator for a two-AV + HV platoon.

It produces logs in the G1 simulator layout (11 columns, see
:data:`pipeline.data.readers.MAT_COLUMNS`) so that the toolkit can ship and
test on data it may redistribute.  The human is the delayed second-order
response of eq. (1), made stochastic in four documented ways:

* **driver-to-driver variability**: each run draws its own K, Tz, gamma, Tw from
  log-normal factors around the nominal values (coefficient of variation
  ``param_cv``) and its own reaction time ``Td ~ N(Td, td_sd)`` (>= 0.05 s);
* **distraction**: episodes arrive as a Poisson process (``distraction_rate``
  per minute); during one (duration uniform in ``distraction_duration``) the
  reaction delay grows by a uniform draw from ``distraction_delay``;
* **behavioural disturbance**: an Ornstein-Uhlenbeck velocity offset
  (stationary std ``disturbance_sd``, time constant ``disturbance_tau``)
  added to the response, the part a GP should learn;
* **sensor noise**: white noise of std ``noise_sd`` on the logged HV velocity,
  and a logging clock that jitters by up to ``clock_jitter`` around ``log_dt``;
* **the gap** (optional, per driver): the response to the spacing error of
  :mod:`pipeline.hv.spacing` (form ``lag``), seen with the same reaction delay;
  without it the human follows the speed ahead only (eq. 1).

The lead AV follows a piecewise-linear speed profile; the second AV tracks it
through a first-order lag ``av_tau``.  The response is integrated on an
internal grid of ``dt_internal`` with the delay applied exactly.
"""

from dataclasses import dataclass

import control
import numpy as np

from pipeline.hv.spacing import error
from pipeline.hv.tf import HumanTF


@dataclass(frozen=True)
class DriverModel:
    """Stochastic driver: nominal eq. (1) parameters plus variability (see module doc)."""

    tf: HumanTF
    param_cv: float = 0.05
    td_sd: float = 0.05
    distraction_rate: float = 1.0
    distraction_duration: tuple = (2.0, 5.0)
    distraction_delay: tuple = (0.3, 1.0)
    disturbance_sd: float = 0.3
    disturbance_tau: float = 3.0
    noise_sd: float = 0.05


def lead_speed(knots, t):
    """Piecewise-linear lead speed through ``knots = [(t0, v0), (t1, v1), ...]``."""
    kt, kv = np.asarray(knots, dtype=float).T
    return np.interp(t, kt, kv)


def _draw_driver(model, rng):
    f = np.exp(rng.normal(0.0, model.param_cv, 4) - 0.5 * model.param_cv**2)
    base = model.tf
    td = max(0.05, base.Td + rng.normal(0.0, model.td_sd))
    return HumanTF(K=base.K * f[0], Tz=base.Tz * f[1], gamma=base.gamma * f[2], Tw=base.Tw * f[3], Td=td)


def _distraction_delay(model, rng, t):
    extra = np.zeros_like(t)
    if model.distraction_rate <= 0:
        return extra
    start = 0.0
    while True:
        start += rng.exponential(60.0 / model.distraction_rate)
        if start >= t[-1]:
            return extra
        dur = rng.uniform(*model.distraction_duration)
        extra[(t >= start) & (t < start + dur)] = rng.uniform(*model.distraction_delay)


def _answer_the_gap(spacing, drv, abcd, u, v2, delay, offset, start_positions, dt):
    """The HV's velocity when it also answers the gap (:mod:`pipeline.hv.spacing`, form ``lag``).

    The driver's delayed view of the spacing error ``e = gap - g0 - h v_H`` drives
    ``k_g / (1 + 2 gamma Tw s + Tw^2 s^2)`` beside eq. (1)'s response to the delayed
    speed ahead; the gap is the simulated one (AV2's position minus the HV's, both
    integrated by the trapezoid rule, as logged).
    """
    A, B, C, D = abcd
    lag = control.sample_system(control.tf2ss(control.tf([spacing.k_g], [drv.Tw**2, 2.0 * drv.gamma * drv.Tw, 1.0])),
                                dt, method="zoh")
    A2, B2, C2 = (np.asarray(m, dtype=float) for m in (lag.A, lag.B, lag.C))
    n = len(u)
    x, x2 = np.zeros(A.shape[0]), np.zeros(A2.shape[0])
    vh, err = np.empty(n), np.empty(n)
    p2 = start_positions[1] + np.concatenate([[0.0], np.cumsum(0.5 * (v2[1:] + v2[:-1]) * dt)])
    ph = start_positions[2]
    lag_steps = delay / dt
    for k in range(n):
        j = k - lag_steps[k]          # the error the driver sees now happened `delay` ago (>= 5 steps)
        if j <= 0:
            e_seen = err[0] if k > 0 else error(p2[0] - ph, 0.0, spacing.g0, spacing.h)
        else:
            j0 = int(j)
            e_seen = err[j0] + (j - j0) * (err[j0 + 1] - err[j0])
        v = (C @ x)[0] + D[0, 0] * u[k] + (C2 @ x2)[0]
        vh[k] = max(v + offset[k], 0.0)
        if k > 0:
            ph += 0.5 * (vh[k] + vh[k - 1]) * dt
        err[k] = error(p2[k] - ph, vh[k], spacing.g0, spacing.h)
        x = A @ x + B[:, 0] * u[k]
        x2 = A2 @ x2 + B2[:, 0] * e_seen
    return vh


def simulate_run(knots, model, rng, duration=180.0, log_dt=0.1, clock_jitter=0.01,
                 dt_internal=0.01, av_tau=0.5, start_positions=(160.46, 140.46, 100.46), spacing=None):
    """Simulate one logged run.

    Parameters
    ----------
    knots : list of (float, float)
        Lead-AV speed profile, ``(time s, speed m/s)``.
    model : DriverModel
    rng : numpy.random.Generator
    duration, log_dt, clock_jitter, dt_internal, av_tau : float
        Run length, logging period and its jitter, integration step, AV2 lag (s).
    start_positions : tuple of 3 float
        Initial positions of AV1, AV2, HV, m.
    spacing : pipeline.hv.spacing.Spacing, optional
        The driver's response to the gap (``lag`` form); none or ``k_g = 0``: eq. (1) alone,
        the velocity-only human (the data this function made before the spacing response).

    Returns
    -------
    log : ndarray, shape (n, 11)
        Columns as in the G1 layout: time; AV1 v, a, p; AV2 v, a, p; HV v, a, p; pedal.
    truth : HumanTF
        The parameters this run's driver was drawn with.
    """
    t = np.arange(0.0, duration + dt_internal / 2, dt_internal)
    n = len(t)
    v1 = lead_speed(knots, t)
    a2 = np.exp(-dt_internal / av_tau)
    v2 = np.empty(n)
    v2[0] = v1[0]
    for k in range(1, n):
        v2[k] = a2 * v2[k - 1] + (1.0 - a2) * v1[k - 1]

    drv = _draw_driver(model, rng)
    if spacing is not None and spacing.k_g != 0.0:
        # a driver who keeps a gap matches the speed ahead: the static gain stays at its nominal value
        # (K != 1 would shift the kept gap by (1 - K) v / k_g, e.g. -13 m at 20 m/s for K = 1.1)
        drv = HumanTF(K=model.tf.K, Tz=drv.Tz, gamma=drv.gamma, Tw=drv.Tw, Td=drv.Td)
    delay = drv.Td + _distraction_delay(model, rng, t)
    u = np.interp(t - delay, t, v2, left=v2[0])
    sysd = control.sample_system(control.tf2ss(drv.rational()), dt_internal, method="zoh")
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sysd.A, sysd.B, sysd.C, sysd.D))
    x = np.zeros(A.shape[0])
    vh = np.empty(n)
    # Ornstein-Uhlenbeck disturbance on the response
    phi = np.exp(-dt_internal / model.disturbance_tau)
    eps = rng.normal(0.0, model.disturbance_sd * np.sqrt(1 - phi**2), n)
    ou = np.empty(n)
    ou[0] = 0.0
    for k in range(1, n):
        ou[k] = phi * ou[k - 1] + eps[k]
    ramp = np.clip(t / 10.0, 0.0, 1.0)  # the driver starts at rest: no offset at t = 0
    if spacing is None or spacing.k_g == 0.0:
        for k in range(n):
            vh[k] = (C @ x)[0] + D[0, 0] * u[k]
            x = A @ x + B[:, 0] * u[k]
        vh = np.maximum(vh + ramp * ou, 0.0)
    else:
        vh = _answer_the_gap(spacing, drv, (A, B, C, D), u, v2, delay, ramp * ou, start_positions, dt_internal)

    # jittered logging clock
    steps = log_dt + rng.uniform(-clock_jitter, clock_jitter, int(duration / log_dt) + 10)
    tl = np.concatenate([[0.0], np.cumsum(steps)])
    tl = np.round(tl[tl <= duration], 2)
    out = np.empty((len(tl), 11))
    out[:, 0] = tl
    for j, v in enumerate((v1, v2, vh)):
        p = start_positions[j] + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt_internal)])
        out[:, 1 + 3 * j] = np.interp(tl, t, v)
        out[:, 2 + 3 * j] = np.interp(tl, t, np.gradient(v, dt_internal))
        out[:, 3 + 3 * j] = np.interp(tl, t, p)
    out[:, 7] = np.maximum(out[:, 7] + rng.normal(0.0, model.noise_sd, len(tl)), 0.0)
    out[:, 10] = np.clip(out[:, 8] / 3.0, 0.0, 1.0)
    return out, drv


#: Lead profiles shaped like the G1 scenarios (1 and 3 share one, 2 the other).
G1_LIKE_PROFILES = {
    1: [(0, 0), (8, 20), (40, 20), (45, 24), (70, 24), (76, 17), (105, 17), (112, 20), (130, 20), (140, 10), (180, 10)],
    2: [(0, 0), (5, 10), (45, 10), (52, 15), (110, 15), (117, 10), (180, 10)],
    3: [(0, 0), (8, 20), (40, 20), (45, 24), (70, 24), (76, 17), (105, 17), (112, 20), (130, 20), (140, 10), (180, 10)],
}
