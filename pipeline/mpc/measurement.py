"""What the controllers see at a step: one rollout (:class:`Measurement`) or a batch in lockstep (:class:`Measurements`)."""

from dataclasses import dataclass

import numpy as np


@dataclass
class Measurement:
    """What the controller sees at step k.

    ``vh_hist`` / ``vl_hist``: HV velocities ``v^H_k, v^H_{k-1}, ..., v^H_{k-4}`` and
    last-AV velocities ``v^{N_a}_{k-1}, ..., v^{N_a}_{k-4}`` (newest first).
    """

    v_av: np.ndarray
    p_av: np.ndarray
    p_h: float
    vh_hist: np.ndarray
    vl_hist: np.ndarray
    v_ref: np.ndarray
    e_hist: np.ndarray = None   # spacing errors e_k..e_{k-4} (a controller that predicts the gap response)


class Measurements:
    """:class:`Measurement` of ``B`` rollouts in one array (what the QP controller reads).

    ``vector`` (B, 2 n_av + 10 + N) holds ``[v_av, p_av, p_h, vh_hist, vl_hist, v_ref]`` per rollout;
    the fields are views of it: ``v_av``, ``p_av`` (B, n_av); ``p_h`` (B,); ``vh_hist`` (B, 5);
    ``vl_hist`` (B, 4); ``v_ref`` (B, N).  From a plant, ``vh_hist`` are the HV velocities a sensor
    measures (the actual, GP-corrected ones); a controller whose prediction starts from its own ARX
    filter replaces them by its states (:meth:`with_vh`) and keeps them as :attr:`measured`.
    A controller whose prediction answers the gap appends the spacing errors it measured
    (:meth:`with_spacing`): ``e_hist`` (B, 5) and a constant 1, after ``v_ref``.
    """

    def __init__(self, v_av, p_av, p_h, vh_hist, vl_hist, v_ref, e_hist=None):
        p_h = np.asarray(p_h, dtype=float)
        self.vector = np.concatenate([v_av, p_av, p_h[:, None], vh_hist, vl_hist, v_ref], axis=1)
        self.n_av = np.shape(v_av)[1]
        self.n_ref = np.shape(v_ref)[1]
        self._measured = None
        if e_hist is not None:
            self.vector = np.concatenate([self.vector, e_hist, np.ones((len(self.vector), 1))], axis=1)

    def __len__(self):
        return len(self.vector)

    def _cols(self, start, stop):
        return self.vector[:, start:stop]

    v_av = property(lambda self: self._cols(0, self.n_av))
    p_av = property(lambda self: self._cols(self.n_av, 2 * self.n_av))
    p_h = property(lambda self: self.vector[:, 2 * self.n_av])
    vh_hist = property(lambda self: self._cols(2 * self.n_av + 1, 2 * self.n_av + 6))
    vl_hist = property(lambda self: self._cols(2 * self.n_av + 6, 2 * self.n_av + 10))
    v_ref = property(lambda self: self._cols(2 * self.n_av + 10, 2 * self.n_av + 10 + self.n_ref))

    @property
    def e_hist(self):
        """The spacing errors ``e_k, ..., e_{k-4}`` (B, 5) appended by :meth:`with_spacing`, or ``None``."""
        start = 2 * self.n_av + 10 + self.n_ref
        return self._cols(start, start + 5) if self.vector.shape[1] > start else None

    def row(self, b):
        """Rollout ``b`` as a :class:`Measurement` (copies)."""
        e = self.e_hist
        return Measurement(v_av=self.v_av[b].copy(), p_av=self.p_av[b].copy(), p_h=float(self.p_h[b]),
                           vh_hist=self.vh_hist[b].copy(), vl_hist=self.vl_hist[b].copy(), v_ref=self.v_ref[b].copy(),
                           e_hist=None if e is None else e[b].copy())

    def _copy(self, vector):
        out = object.__new__(Measurements)
        out.vector, out.n_av, out.n_ref = vector, self.n_av, self.n_ref
        out._measured = self._measured
        return out

    @property
    def measured(self):
        """The HV velocities a sensor measured (B, 5): ``vh_hist`` unless :meth:`with_vh` replaced it."""
        return self.vh_hist if self._measured is None else self._measured

    def with_vh(self, vh, measured=None):
        """A copy whose ``vh_hist`` is ``vh`` (the prediction's start states), keeping the measured velocities."""
        out = self._copy(self.vector.copy())
        out.vector[:, 2 * self.n_av + 1:2 * self.n_av + 6] = vh
        out._measured = np.array(self.measured if measured is None else measured, copy=True)
        return out

    def with_spacing(self, e_hist):
        """A copy with the spacing errors ``e_hist`` (B, 5) = ``e_k..e_{k-4}`` and a constant 1 appended."""
        if self.e_hist is not None:
            raise ValueError("the measurements already hold spacing errors")
        return self._copy(np.concatenate([self.vector, e_hist, np.ones((len(self.vector), 1))], axis=1))

    def subset(self, rows):
        """The measurements of the rollouts ``rows`` (an index array)."""
        out = self._copy(self.vector[rows])
        out._measured = None if self._measured is None else self._measured[rows]
        return out

    @classmethod
    def stack(cls, rows):
        """The batch of single :class:`Measurement` ``rows``."""
        keys = ("v_av", "p_av", "p_h", "vh_hist", "vl_hist", "v_ref") + (("e_hist",) if rows[0].e_hist is not None
                                                                        else ())
        return cls(**{k: np.array([getattr(r, k) for r in rows], dtype=float) for k in keys})
