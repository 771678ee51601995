r"""The human who answers to the gap: eq. (1) driven by a command with a spacing term.

The velocity-only model of the paper lets the human follow the velocity of the
vehicle ahead, ``v^H = G_H(s) v^{N_a}`` (eq. 1).  Here the driver's command adds
a response to the *spacing error*, the gap beyond a constant-time-headway gap:

.. math::
    u = v^{N_a} + k_g \left( (p^{N_a} - p^H) - g_0 - h\,v^H \right), \qquad
    v^H = G_H(s)\,u ,

so the spacing response shares eq. (1)'s dynamics and its delay ``T_d``, and
with ``k_g = 0`` the model is eq. (1) exactly.  Discretised, eq. (3) gains an
exogenous spacing input with coefficients ``k_g b_i``:

.. math::
    v^H_k = -\sum_{i=1}^4 c_i v^H_{k-i} + \sum_{i=1}^4 b_i v^{N_a}_{k-i}
            + \sum_{i=1}^4 k_g b_i\, e_{k-i}, \qquad
    e_k = p^{N_a}_k - p^H_k - g_0 - h v^H_k ,

computed as eq. (3) with the command ``u_k = v^{N_a}_k + k_g e_k`` in place of
the velocity of the vehicle ahead (one recursion, :func:`pipeline.hv.arx.recursion`).
A free run integrates the HV's own position by the trapezoid rule,
``p^H_{k} = p^H_{k-1} + T (v^H_{k-1} + v^H_k) / 2``, so the gap it answers to is
the simulated one.  (The trapezoid, not eq. (13b)'s forward step: a logged
position is the integral of the logged velocity, and the forward step lags it by
``T/2`` times the velocity change, about 1 m over a run, which the fit would
otherwise absorb in the delay.)
"""

import warnings
from dataclasses import dataclass, field

import numpy as np

from pipeline.hv.arx import ARX, ORDER, free_run_columns, recursion
from pipeline.hv.arx import spacing_error as error  # noqa: F401  (re-exported: the one formula, pipeline.hv.arx)
from pipeline.hv.tf import HumanTF


@dataclass(frozen=True)
class Spacing:
    """The spacing response's parameters.

    Parameters
    ----------
    k_g : float
        Spacing gain, 1/s: m/s of command per m of spacing error.
    g0 : float
        Gap at standstill, m (positions as logged: it includes the vehicle length).
    h : float
        Time headway, s.
    """

    k_g: float = 0.0
    g0: float = 0.0
    h: float = 0.0

    NAMES = ("k_g", "g0", "h")

    def to_dict(self):
        return {n: float(getattr(self, n)) for n in self.NAMES}


FORMS = ("lag", "command")


@dataclass(frozen=True)
class HumanModel:
    """Eq. (1) plus the spacing response (:class:`Spacing`); ``k_g = 0`` is eq. (1).

    Parameters
    ----------
    tf : HumanTF
    spacing : Spacing
    form : {"lag", "command"}
        How the spacing error reaches the velocity.  ``lag``: through eq. (1)'s
        denominator and delay without its zero, ``k_g e^{-T_d s} / (1 + 2 gamma T_w s + T_w^2 s^2)``
        (the HV's acceleration answers the spacing error); ``command``: through all of
        eq. (1), as part of the command ``u = v_L + k_g e`` (the zero then also answers
        the error's rate, ``k_g T_z (v_L - v_H)``).
    """

    tf: HumanTF
    spacing: Spacing = field(default_factory=Spacing)
    form: str = "lag"

    NAMES = HumanTF.NAMES + Spacing.NAMES

    def __post_init__(self):
        if self.form not in FORMS:
            raise ValueError(f"spacing form {self.form!r}: use one of {', '.join(FORMS)}")

    def discretise(self, dt, pade_order=2):
        """The discrete model: eq. (1)'s ARX and the spacing input's coefficients (:class:`DiscreteHuman`)."""
        arx = self.tf.discretise(dt, pade_order)
        k_g = self.spacing.k_g
        if k_g == 0.0:
            s = (0.0,) * ORDER
        elif self.form == "command":
            s = tuple(k_g * x for x in arx.b)
        else:
            from scipy.signal import BadCoefficients   # with python-control, only where a model is discretised

            with warnings.catch_warnings():   # scipy flags the zero leading numerator coefficient (Tz = 0)
                warnings.simplefilter("ignore", BadCoefficients)
                lag = HumanTF(K=k_g, Tz=0.0, gamma=self.tf.gamma, Tw=self.tf.Tw, Td=self.tf.Td).discretise(dt, pade_order)
            if not np.allclose(lag.c, arx.c, rtol=1e-9, atol=1e-12):
                raise ValueError("the spacing lag's discrete poles differ from eq. (1)'s")
            s = lag.b
        return DiscreteHuman(arx=arx, s=tuple(float(x) for x in s), g0=self.spacing.g0, h=self.spacing.h)

    @classmethod
    def from_array(cls, x, form="lag"):
        x = [float(v) for v in x]
        n = len(HumanTF.NAMES)
        return cls(tf=HumanTF.from_array(x[:n]), spacing=Spacing(*x[n:]), form=form)

    def to_dict(self):
        return {**self.tf.to_dict(), **self.spacing.to_dict()}

    @classmethod
    def from_dict(cls, d, form="lag"):
        return cls.from_array([d.get(n, 0.0) for n in cls.NAMES], form)


@dataclass(frozen=True)
class DiscreteHuman:
    """Eq. (3) with the exogenous spacing input: ``arx``, the input's coefficients ``s``, ``g0``, ``h``."""

    arx: ARX
    s: tuple
    g0: float
    h: float

    def free_run(self, v_leader, p_leader, p_h0, dt):
        """:func:`free_run` of this model."""
        return free_run(self.arx.c, self.arx.b, self.s, self.g0, self.h, v_leader, p_leader, p_h0, dt)

    def free_runs(self, traces, dt):
        """The simulated HV velocity of each ``(v_leader, p_leader, p_h0)`` trace, side by side in one :func:`free_run`.

        The traces are padded to the longest with their last sample (a causal recursion never reads the padding
        back into a trace's own samples); each column's arithmetic is a lone trace's, so the floats are the same.

        Examples
        --------
        >>> m = HumanModel(HumanTF(K=1.0, Tz=1.0, gamma=0.8, Tw=1.0, Td=0.3), Spacing(0.2, 5.0, 1.5)).discretise(0.1)
        >>> vl, pl = np.full(50, 10.0), 30.0 + np.arange(50.0)
        >>> a, b = m.free_runs([(vl, pl, 0.0), (vl[:20], pl[:20], 5.0)], 0.1)
        >>> bool(np.array_equal(a, m.free_run(vl, pl, 0.0, 0.1)[0])), len(b)
        (True, 20)
        """
        vl, pl = side_by_side([t[0] for t in traces]), side_by_side([t[1] for t in traces])
        v = self.free_run(vl, pl, np.array([float(t[2]) for t in traces]), dt)[0]
        return [v[:len(t[0]), j] for j, t in enumerate(traces)]

    def error_step(self, steps):
        """The HV velocity's answer to a spacing error of 1 m held from step 0 on (m/s per m) at steps 0..``steps - 1``.

        The open-loop step response of the spacing input alone (the vehicle ahead at rest, the error not fed
        back): how much of the gap response a prediction over ``steps`` samples can see.

        Examples
        --------
        >>> m = HumanModel(HumanTF(K=1.0, Tz=1.0, gamma=0.8, Tw=1.0, Td=0.3), Spacing(0.2, 5.0, 1.5)).discretise(0.1)
        >>> r = m.error_step(2000)
        >>> bool(abs(r[-1] - 0.2) < 1e-3)     # the steady state is k_g
        True
        """
        y = [0.0] * ORDER
        zero, one = (0.0,) * ORDER, (1.0,) * ORDER
        out = np.empty(int(steps))
        for k in range(int(steps)):
            e = [1.0 if k - i >= 0 else 0.0 for i in range(1, ORDER + 1)] if k < ORDER else one
            v = recursion(self.arx.c, zero, y, zero, self.s, e)
            y = [v, y[0], y[1], y[2]]
            out[k] = v
        return out


def side_by_side(traces):
    """The traces as the columns of one ``(longest, len(traces))`` array, each padded after its end with its
    last sample: a batch that a causal recursion runs in one pass (the padding never reaches a trace's own samples).

    Examples
    --------
    >>> side_by_side([[1.0, 2.0, 3.0], [4.0]]).tolist()
    [[1.0, 4.0], [2.0, 4.0], [3.0, 4.0]]
    """
    out = np.empty((max((len(x) for x in traces), default=0), len(traces)))
    for j, x in enumerate(traces):
        out[:len(x), j] = x
        out[len(x):, j] = x[-1] if len(x) else 0.0
    return out


def free_run(c, b, s, g0, h, v_leader, p_leader, p_h0, dt):
    """Free run of eq. (3) with the spacing input, for one model or a batch of models and traces.

    ``v^H_k = recursion(c, b) + sum_i s_i e_{k-i}`` with ``e_k = p^{N_a}_k - p^H_k - g0 - h v^H_k``
    and ``p^H_k = p^H_{k-1} + T (v^H_{k-1} + v^H_k) / 2``.  Histories before the first sample are zero (the
    run starts at rest), as in :meth:`pipeline.hv.arx.ARX.simulate`, which this equals
    bit for bit when ``s`` is zero.

    Parameters
    ----------
    c, b, s : array_like, shape (4,) or (4, m)
        ARX coefficients and the spacing input's, one column per model of the batch.
    g0, h : float or array_like, shape (m,)
        Standstill gap and time headway of the spacing error.
    v_leader, p_leader : array_like, shape (n,) or (n, m)
        Velocity and position of the vehicle ahead.
    p_h0 : float or array_like, shape (m,)
        The HV's position at the first sample.
    dt : float
        Sample time, s.

    Returns
    -------
    v_h, p_h : ndarray, shape of ``v_leader`` broadcast against the models
        Simulated HV velocity and position.

    Examples
    --------
    >>> from pipeline.hv.arx import ARX
    >>> m = ARX(c=(-0.5, 0.0, 0.0, 0.0), b=(0.5, 0.0, 0.0, 0.0))
    >>> v, p = free_run(m.c, m.b, [0.0] * 4, 0.0, 0.0, [1.0, 1.0, 1.0], [10.0, 10.1, 10.2], 0.0, 0.1)
    >>> v.tolist() == m.simulate([1.0, 1.0, 1.0]).tolist()
    True
    """
    vl = np.asarray(v_leader, dtype=float)
    c, b, s = (np.asarray(np.broadcast_arrays(*[np.asarray(x, dtype=float) for x in coef]), dtype=float)
               for coef in (c, b, s))
    shape = np.broadcast_shapes(vl.shape[1:], c.shape[1:], s.shape[1:], np.shape(g0))
    n, m = len(vl), int(np.prod(shape, dtype=int))

    def flat(x, lead):   # (lead,) + a shape broadcasting (trailing) to ``shape`` -> (lead, m)
        x = x.reshape((lead,) + (1,) * (len(shape) + 1 - x.ndim) + x.shape[1:])
        return np.broadcast_to(x, (lead,) + shape).reshape(lead, m)

    def per_model(x):    # a float or a shape broadcasting to ``shape`` -> (m,)
        return np.broadcast_to(np.asarray(x, dtype=float), shape).reshape(m)

    v, p = free_run_columns(flat(c, 4), flat(b, 4), flat(vl, n), s=flat(s, 4), g0=per_model(g0), h=per_model(h),
                            p_leader=flat(np.asarray(p_leader, dtype=float), n), p_h0=per_model(p_h0), dt=dt)
    return v.reshape((n,) + shape), p.reshape((n,) + shape)
