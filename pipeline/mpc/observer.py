"""The controller's own ARX filter: the HV's eq. (3) states computed from the last AV's velocity alone.

The ARX part of the HV model (eq. 3, the plant's eq. 13) runs open loop on the
velocity of the vehicle ahead, which is an AV: the controller knows that velocity
and can run the same recursion itself, from rest, rather than be told the plant's
internal states.  With ``prediction_start: arx`` the horizon's HV prediction
(21d) starts from these states; with ``measured`` from the HV velocities a sensor
measures (the published code's convention).  For the controller's own plant the
filter reproduces the plant's ARX states exactly (the same recursion on the same
inputs).
"""

import numpy as np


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

    def __init__(self, arx):
        self.arx = arx
        self.reset(1)

    def reset(self, batch):
        self.states = np.zeros((int(batch), 5))

    def update(self, vl_hist):
        """Advance to the current step given ``vl_hist`` (B, 4) = ``v^{N_a}_{k-1..k-4}``; the states
        ``v^H_k, ..., v^H_{k-4}`` (B, 5).  Call once per step, from the first step of a rollout on."""
        h = self.states
        new = self.arx.step([h[:, 0], h[:, 1], h[:, 2], h[:, 3]], [vl_hist[:, 0], vl_hist[:, 1], vl_hist[:, 2],
                                                                    vl_hist[:, 3]])
        self.states = np.column_stack([new, h[:, :4]])
        return self.states
