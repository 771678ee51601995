"""Delayed second-order human response, eq. (1), and its discretisation, eq. (2).

The delay is replaced by a Pade approximant and the product is sampled with a
zero-order hold, giving the ARX model of eq. (3).  Identification fits the
parameters through the same map, so the fitted delay means the same thing in
continuous and discrete time.

``control`` (python-control, which imports scipy.signal and matplotlib's pyplot: seconds) is
imported by the methods that use it, so that a stage which only reads a fitted model does not pay it.
"""

from dataclasses import asdict, dataclass

import numpy as np

from pipeline.hv.arx import ARX, ORDER


@dataclass(frozen=True)
class HumanTF:
    r"""Parameters of eq. (1).

    .. math::
        G_H(s) = K \frac{1 + T_z s}{1 + 2\gamma T_w s + T_w^2 s^2} e^{-T_d s}

    Parameters
    ----------
    K : float
        Static gain.
    Tz : float
        Zero time constant, s.
    gamma : float
        Damping coefficient.
    Tw : float
        Time constant of the second-order lag, s (the paper calls it the natural
        frequency; it enters as a time constant).
    Td : float
        Reaction delay, s.

    Examples
    --------
    >>> eq11 = HumanTF(K=1.0, Tz=6.96, gamma=0.65, Tw=4.76, Td=0.512)
    >>> arx = eq11.discretise(dt=0.1)
    >>> [round(x, 4) for x in arx.c]
    [-3.0227, 3.3543, -1.6329, 0.3014]
    """

    K: float
    Tz: float
    gamma: float
    Tw: float
    Td: float

    NAMES = ("K", "Tz", "gamma", "Tw", "Td")

    def rational(self):
        """The rational part of eq. (1) as a :class:`control.TransferFunction`."""
        import control

        return control.tf([self.K * self.Tz, self.K], [self.Tw**2, 2.0 * self.gamma * self.Tw, 1.0])

    def pade_delay(self, order=2):
        """Pade approximant of :math:`e^{-T_d s}` as a transfer function (:func:`control.pade`).

        References
        ----------
        G. A. Baker, P. Graves-Morris, *Pade Approximants*, 2nd ed., Cambridge University Press, 1996;
        G. F. Franklin, J. D. Powell, A. Emami-Naeini, *Feedback Control of Dynamic Systems* (the Pade
        approximation of a time delay).
        """
        import control

        num, den = control.pade(self.Td, order)
        return control.tf(num, den)

    def continuous(self, pade_order=2):
        """Rational part times the Pade delay (a proper rational transfer function)."""
        return self.rational() * self.pade_delay(pade_order)

    def discretise(self, dt, pade_order=2):
        """ZOH discretisation of :meth:`continuous`, eq. (2), returned as an :class:`ARX`.

        Parameters
        ----------
        dt : float
            Sample time, s.
        pade_order : int
            Order of the Pade approximant; 2 gives the 4th-order ARX of eq. (3).

        Returns
        -------
        ARX
        """
        if pade_order != 2:
            raise ValueError("eq. (3) is fourth order: it needs a second-order Pade approximant")
        import control

        gd = control.sample_system(self.continuous(pade_order), dt, method="zoh")
        num = np.atleast_1d(np.squeeze(gd.num[0][0])).astype(float)
        den = np.atleast_1d(np.squeeze(gd.den[0][0])).astype(float)
        num, den = num / den[0], den / den[0]
        if len(den) != ORDER + 1:
            raise ValueError(f"discretised model has order {len(den) - 1}, expected {ORDER}")
        num = np.concatenate([np.zeros(ORDER - len(num)), num])
        return ARX(c=den[1:], b=num)

    def as_array(self):
        return np.array([getattr(self, n) for n in self.NAMES])

    @classmethod
    def from_array(cls, x):
        return cls(**{n: float(v) for n, v in zip(cls.NAMES, x)})

    def to_dict(self):
        return {k: float(v) for k, v in asdict(self).items()}
