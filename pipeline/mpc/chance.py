"""The chance constraint (21h) for a temporally correlated HV deviation.

Eq. (15d)/(21f) sums the GP variances of the horizon's stages as if each step's
deviation were fresh.  Here the HV velocity at stage ``j`` of the horizon deviates
from the model by ``s_j z_{k+j}`` with ``s_j`` the GP's predictive standard
deviation at that stage (latent, plus the observation noise with
``deviation_noise``) and ``z`` a stationary AR(1) process of coefficient ``rho``.
The HV position after ``i + 1`` steps sums the velocities of stages ``j0..i``
(``j0 = 1`` when the prediction starts from the measured velocity, whose
deviation is already in it), so

.. math::
    \\operatorname{Var}(p_{k+i+1}) = T^2 \\sum_{j,l=j_0}^{i} s_j s_l C_{jl}, \\qquad
    C_{jl} = \\rho^{|j-l|} - \\rho^{j+l} [\\text{conditional}],

and, given the deviation ``z_k`` measured at this step (``residual_measured``), the
mean moves by ``T sum_{j=j0}^{i} s_j rho^j z_k``.  With ``rho = 0``, no
conditioning, no noise and ``j0 = 0`` this is eq. (15d).

Beyond the horizon the measured deviation's expectation keeps decaying, so the HV is
still expected to close ``T s_{N-1} z_k sum_{j>=N} rho^j = T s_{N-1} z_k rho^N / (1 - rho)``
of the gap after the last stage (``residual_tail``; :func:`tail_closure`, the
deviation's sd held at the last stage's).  It matters where the AVs cannot outrun a
persistently faster HV once they reach their speed limit: the last stage's gap then
holds that closure too (a terminal condition on the mean; the tail's variance grows
without bound for ``rho -> 1`` and is left out).

:func:`position_moments` is the reference implementation (numpy, any batch); the
CasADi controller takes its margins from it, the QP engine from :class:`Margins`, the same
arithmetic in the same order compiled for one settings (equal bit for bit, a test checks it),
since at one rollout the numpy calls' overhead was a third of a GP-MPC step.
"""

import numpy as np
from numba import njit


def stage_sd(var_d, noise, deviation_noise):
    """``s_j``: the deviation's standard deviation at each stage from the latent variances ``var_d``."""
    return np.sqrt(np.asarray(var_d, dtype=float) + (noise if deviation_noise else 0.0))


def correlation(N, rho, conditional):
    """``C`` (N, N): ``rho^|j-l|`` minus ``rho^(j+l)`` when conditioned on the deviation at this step."""
    j = np.arange(N)
    C = rho ** np.abs(j[:, None] - j[None, :])
    if conditional:
        C = C - rho ** (j[:, None] + j[None, :])
    return C


def position_moments(s, T, rho, conditional=False, z_now=None, first=0):
    """Variance and mean shift of the predicted HV position at stages ``i = 0..N-1`` (positions ``k+1..k+N``).

    Parameters
    ----------
    s : array_like (..., N)
        Per-stage deviation standard deviations.
    T : float
    rho : float
    conditional : bool
        Condition on the measured standardised deviation ``z_now``.
    z_now : array_like (...,), optional
        The deviation measured at this step, standardised (needed with ``conditional``).
    first : {0, 1}
        The first stage whose velocity is uncertain (1 when the prediction starts from the measured velocity).

    Returns
    -------
    var : ndarray (..., N)
    shift : ndarray (..., N)

    Examples
    --------
    >>> var, shift = position_moments([1.0, 1.0, 1.0], 0.1, 0.0)
    >>> [round(float(v), 4) for v in var], shift.tolist()
    ([0.01, 0.02, 0.03], [0.0, 0.0, 0.0])
    """
    s = np.asarray(s, dtype=float)
    N = s.shape[-1]
    w = s * (np.arange(N) >= first)
    C = correlation(N, rho, conditional)
    P = w[..., :, None] * w[..., None, :] * C
    var = T * T * np.diagonal(np.cumsum(np.cumsum(P, axis=-1), axis=-2), axis1=-2, axis2=-1)
    shift = np.zeros_like(w)
    if conditional:
        z = np.asarray(z_now, dtype=float)[..., None]
        shift = T * np.cumsum(w * rho ** np.arange(N) * z, axis=-1)
    return np.maximum(var, 0.0), shift


def tail_closure(s_last, T, rho, N, z_now):
    """Expected HV position gained after stage ``N - 1`` from the deviation ``z_now`` measured now (m).

    ``T s_last z_now sum_{j>=N} rho^j``, the deviation's standard deviation held at ``s_last``.

    Examples
    --------
    >>> round(float(tail_closure(1.0, 0.1, 0.5, 2, 2.0)), 6)   # 0.1 * 2 * (0.25 + 0.125 + ...)
    0.1
    """
    return T * np.asarray(s_last, dtype=float) * rho**N / (1.0 - rho) * np.asarray(z_now, dtype=float)


def moments(var_d, noise, settings, z_now=None):
    """:func:`position_moments` as the settings ask for it, from the latent variances ``var_d``: ``(var, shift, s)``.

    ``s`` are the per-stage deviation standard deviations (:func:`stage_sd`); the first uncertain stage is 1
    when the prediction starts from the measured velocity."""
    s = settings
    sd = stage_sd(var_d, noise, s.deviation_noise)
    var, shift = position_moments(sd, s.T, s.residual_rho, s.residual_measured, z_now,
                                  1 if s.prediction_start == "measured" else 0)
    return var, shift, sd


def margins(var_d, noise, settings, z_now=None, z_p=None):
    """Margin (21h) and mean shift per stage for the settings' chance constraint: ``(margin, shift)`` (..., N).

    With ``residual_tail`` the last stage's margin also holds :func:`tail_closure` (the shift stays the
    prediction's, so that the calibration compares predicted and realised positions)."""
    from scipy.stats import norm

    s = settings
    var, shift, sd = moments(var_d, noise, s, z_now)
    z_p = float(norm.ppf(s.p_def)) if z_p is None else z_p
    margin = s.delta + s.delta_ext + z_p * np.sqrt(var + 1e-12)
    if s.residual_tail:
        margin = np.broadcast_to(margin, np.broadcast_shapes(margin.shape, shift.shape)).copy()
        margin[..., -1] += tail_closure(sd[..., -1], s.T, s.residual_rho, sd.shape[-1], z_now)
    return margin, shift


class Margins:
    """:func:`margins` for fixed settings (horizon ``settings.N``), compiled: ``Margins(settings, z_p)(var_d, noise, z_now)``.

    The numbers are :func:`margins`'s bit for bit: the correlation matrix and the powers of ``rho`` are
    computed once with numpy as :func:`position_moments` computes them, and the compiled loop adds in
    the order of its cumulative sums.

    Examples
    --------
    >>> from pipeline.mpc.settings import Settings
    >>> s = Settings(N=3, residual_rho=0.9, residual_measured=True, deviation_noise=True)
    >>> var_d, z = np.array([[0.2, 0.3, 0.4]]), np.array([1.5])
    >>> fast, reference = Margins(s, 1.64)(var_d, 0.5, z), margins(var_d, 0.5, s, z, 1.64)
    >>> all(np.array_equal(a, b) for a, b in zip(fast, reference))
    True
    """

    def __init__(self, settings, z_p):
        s = settings
        N = s.N
        self.s, self.z_p = s, float(z_p)
        self.C = np.ascontiguousarray(correlation(N, s.residual_rho, s.residual_measured), dtype=float)
        self.rho_j = np.asarray(s.residual_rho ** np.arange(N), dtype=float)
        self.first = 1 if s.prediction_start == "measured" else 0
        self.rho_N = s.residual_rho**N      # tail_closure's factors, as it computes them

    def __call__(self, var_d, noise, z_now=None):
        s = self.s
        if (s.residual_measured or s.residual_tail) and z_now is None:
            raise ValueError("this chance constraint is conditioned on the measured deviation: pass z_now")
        var_d = np.ascontiguousarray(var_d, dtype=float).reshape(-1, self.C.shape[0])
        z = np.zeros(len(var_d)) if z_now is None else np.ascontiguousarray(z_now, dtype=float).reshape(-1)
        return margin_loop(var_d, noise if s.deviation_noise else 0.0, s.T, self.C, self.rho_j, self.first,
                        s.residual_measured, z, s.delta + s.delta_ext, self.z_p, s.residual_tail, self.rho_N,
                        1.0 - s.residual_rho)


@njit(cache=True)
def margin_loop(var_d, noise, T, C, rho_j, first, conditional, z, dd, z_p, tail, rho_N, one_minus_rho):
    """:func:`margins` for ``B`` rollouts (``var_d`` (B, N)): ``(margin, shift)``, the operations in numpy's order."""
    B, N = var_d.shape
    margin, shift = np.empty((B, N)), np.zeros((B, N))
    w = np.empty(N)
    TT = T * T
    for b in range(B):
        for j in range(N):
            sd = np.sqrt(var_d[b, j] + noise)
            w[j] = sd * (1.0 if j >= first else 0.0)
        # var_i = T^2 (cumsum over rows of the cumsum over columns of P)[i, i], P = w w' * C
        for i in range(N):
            acc = 0.0
            for k in range(i + 1):
                r = 0.0                       # row k's cumulative sum up to column i
                for l in range(i + 1):
                    p = w[k] * w[l] * C[k, l]
                    r = p if l == 0 else r + p
                acc = r if k == 0 else acc + r
            v = TT * acc
            if v < 0.0:
                v = 0.0
            margin[b, i] = dd + z_p * np.sqrt(v + 1e-12)
        if conditional:
            c = 0.0
            for j in range(N):
                t = w[j] * rho_j[j] * z[b]
                c = t if j == 0 else c + t
                shift[b, j] = T * c
        if tail:
            margin[b, N - 1] += T * np.sqrt(var_d[b, N - 1] + noise) * rho_N / one_minus_rho * z[b]
    return margin, shift
