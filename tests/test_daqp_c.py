"""DAQP called from compiled code (pipeline.mpc.daqp_c, pipeline.mpc.sqp) against the daqp.Model path, bit for bit."""

import daqp
import numpy as np
import pytest

from pipeline.gp.grid import tabulate
from pipeline.mpc import daqp_c
from pipeline.mpc.engine import run
from pipeline.mpc.plant import Plant, initial_positions
from pipeline.mpc.qp import DAQP_SETTINGS, QPController
from pipeline.mpc.settings import Settings
from helpers import ARX, make_exact_gp, make_gp
from helpers import GP_AR1, SCENARIOS, rngs

pytestmark = pytest.mark.skipif(not daqp_c.available()[0], reason=f"compiled DAQP path: {daqp_c.available()[1]}")


def random_qps(n=20, mA=40, count=200, seed=0):
    """A sequence of related QPs as the SQP makes them: f and bounds every time, A often, H now and then."""
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    H0 = M @ M.T + n * np.eye(n)
    A0 = rng.normal(size=(mA, n))
    bu = np.concatenate([np.full(n, 2.0), rng.uniform(0.2, 2.0, mA)])
    sense = np.zeros(n + mA, dtype=np.int32)
    sense[n + mA // 2:] = 8                     # the second half of the rows soft
    for k in range(count):
        A = None if k % 3 == 0 else A0 + 0.05 * rng.normal(size=A0.shape)
        G = rng.normal(size=(n, n))
        H = None if k % 4 else H0 + 0.1 * G @ G.T
        yield H0, A0, sense, 3.0 * rng.normal(size=n), A, bu + 0.2 * np.abs(rng.normal(size=bu.shape)), -bu, H


def test_qp_equals_daqp_model_bit_for_bit():
    """Every QP of a sequence (setup, f/bound updates, new rows, a Hessian of its own and back): the same x,
    multipliers and exit flag as daqp.Model with the QP engine's settings and soft weights."""
    n, m = 20, 60
    ws = daqp_c.Workspaces(1, n, m, DAQP_SETTINGS, 0.5, 3.0)
    model, own_h = None, False
    flags = []
    for H0, A0, sense, f, A, hi, lo, H in random_qps():
        if model is None:       # as QPController._qp sets a workspace up
            model = daqp.Model()
            model.settings = DAQP_SETTINGS
            model.setup(H0 if H is None else H, f, A0 if A is None else A, hi, lo, sense)
            model.soft_weights(rho_l=np.full(m, 0.5), rho_u=np.full(m, 0.5), w_l=np.full(m, 3.0), w_u=np.full(m, 3.0))
            own_h = H is not None
        elif H is not None or own_h:
            model.update(H=H0 if H is None else H, f=f, A=A0 if A is None else A, bupper=hi, blower=lo)
            own_h = H is not None
        elif A is None:
            model.update(f=f, bupper=hi, blower=lo)
        else:
            model.update(f=f, A=A, bupper=hi, blower=lo)
        x, _, flag, info = model.solve()
        got = daqp_c.qp(ws.state, 0, f, A0 if A is None else A, A is not None, hi, lo, H0 if H is None else H,
                        H is not None, H0, sense)
        np.testing.assert_array_equal(ws.x[0], x)
        np.testing.assert_array_equal(ws.lam[0], info["lam"])
        assert got == flag
        flags.append(flag)
    assert set(flags) >= {1} and len(flags) == 200


#: every step that needs a second SQP iteration falls back to IPOPT, and its workspace is set up afresh
FALLBACKS = {"qp_max_iter": 2, "qp_tol": 1e-30}


def both_paths(kind, extra, rollouts, duration, wrap=lambda plant: plant):
    """Closed loops of a lockstep batch of ``rollouts`` through the daqp.Model path and the compiled path (whose
    plant is ``wrap(plant)``), braking, the same draws: ``(daqp.Model record, compiled record)``."""
    ctrl_gp, plant_gp = make_gp(), tabulate(make_exact_gp(), spacing=0.5)[0]
    s = Settings(**extra)
    p_av, p_h = initial_positions(2, 20.0)
    recs = []
    for compiled in (False, True):
        ctrl = QPController(kind, s, arx=ARX, gp=ctrl_gp, compiled=compiled)
        assert ctrl.compiled is compiled
        plant = Plant(ARX, plant_gp, 0.1, p_av, p_h, rngs=rngs(range(rollouts)), correlation=0.9)
        recs.append(run(ctrl, wrap(plant) if compiled else plant, SCENARIOS["braking"], duration, 0.1, s.N))
    return recs


@pytest.mark.parametrize("kind, extra", [("nominal", {}), ("csm", {}), ("gp", {}), ("gp", GP_AR1),
                                         pytest.param("gp", FALLBACKS, marks=pytest.mark.slow)],
                         ids=["nominal", "csm", "gp", "gp_ar1", "gp_fallbacks"])
def test_compiled_closed_loops_equal_the_daqp_model_path(kind, extra):
    """A lockstep batch of closed loops (the Monte Carlo's case) with the compiled QPs equals the daqp.Model path
    bit for bit: controls, iterations, slacks, margins, with the GP-MPC's SQP iterating on the way, and with
    IPOPT fallbacks, after which a rollout's workspace is set up afresh."""
    old, new = both_paths(kind, extra, 6, 25.0)
    for key in ("acc", "p_av", "ph", "iterations", "slack_sum", "margin", "status", "fallback"):
        np.testing.assert_array_equal(new[key], old[key], err_msg=key)
    if kind == "gp":        # the SQP iterated
        assert old["iterations"].max() >= 2
    if extra is FALLBACKS:  # some steps fell back to IPOPT, and their workspaces were set up afresh
        assert 0 < old["fallback"].sum() < old["fallback"].size


class _OtherLayouts:
    """A plant whose measurements come as a Fortran-ordered array every other step (what a caller may hand in)."""

    def __init__(self, plant):
        self.plant, self.k = plant, 0

    def __getattr__(self, name):
        return getattr(self.plant, name)

    def measure(self, v_ref):
        m = self.plant.measure(v_ref)
        self.k += 1
        if self.k % 2:
            m.vector = np.asfortranarray(m.vector)
        return m


@pytest.mark.parametrize("kind, extra", [("nominal", {}), ("gp", GP_AR1)], ids=["nominal", "gp_ar1"])
def test_compiled_step_takes_measurements_in_any_memory_layout(kind, extra):
    """The compiled step calls the overload it resolved at the first step (``qp_compiled.resolved``), which reads its
    arguments as the types it was compiled for; a batch whose measurements change memory layout from step to
    step still gives the daqp.Model path's numbers bit for bit."""
    old, new = both_paths(kind, extra, 5, 10.0, wrap=_OtherLayouts)
    for key in ("acc", "p_av", "ph", "iterations", "slack_sum", "margin", "status"):
        np.testing.assert_array_equal(new[key], old[key], err_msg=key)


def test_unavailable_path_is_refused_with_the_reason(monkeypatch):
    monkeypatch.setitem(daqp_c._STATE, "why", "daqp 9.9 installed")
    monkeypatch.delitem(daqp_c._STATE, "fns", raising=False)
    assert daqp_c.available() == (False, "daqp 9.9 installed")
    assert QPController("csm", Settings(), compiled=True).compiled is False
    with pytest.raises(RuntimeError, match="daqp 9.9"):
        daqp_c.Workspaces(1, 20, 60, DAQP_SETTINGS, 0.5, 3.0)
