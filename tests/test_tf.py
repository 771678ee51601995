"""Eq. (1) -> eq. (2)-(3): the paper's TF gives the paper's ARX coefficients."""

import numpy as np
import pytest
import scipy.signal

from pipeline import paper
from pipeline.hv.arx import ARX
from pipeline.hv.tf import HumanTF

EQ11 = HumanTF(**paper.EQ11)
PAPER_ARX = paper.EQ11_ARX   # published in Sec. 2.4 of the paper


@pytest.mark.parametrize("name,value", PAPER_ARX.items())
def test_paper_tf_discretises_to_paper_coefficients(name, value):
    arx = EQ11.discretise(dt=0.1, pade_order=2)
    coeffs = arx.c if name[0] == "c" else arx.b
    assert round(coeffs[int(name[1]) - 1], 4) == pytest.approx(value, abs=1e-12)


def test_dc_gain_is_K():
    # At z = 1 the discrete model keeps the continuous static gain K (ZOH, Pade has unit DC gain).
    for K in (0.7, 1.0, 1.3):
        arx = HumanTF(K=K, Tz=2.0, gamma=0.8, Tw=3.0, Td=0.6).discretise(0.1)
        assert sum(arx.b) / (1 + sum(arx.c)) == pytest.approx(K, rel=1e-9)


def test_simulate_matches_linear_filter():
    # ARX.simulate (the step recursion) equals scipy's direct-form filter of eq. (2).
    arx = EQ11.discretise(0.1)
    u = np.random.default_rng(1).normal(10, 2, 500)
    ref = scipy.signal.lfilter(np.r_[0.0, arx.b], np.r_[1.0, arx.c], u)
    np.testing.assert_allclose(arx.simulate(u), ref, rtol=0, atol=1e-10)


def test_simulate_batch_is_simulate_bit_for_bit():
    # traces of different lengths side by side: each equals its own simulate exactly, and scipy's filter
    arx = EQ11.discretise(0.1)
    rng = np.random.default_rng(2)
    us = [rng.normal(10, 2, n) for n in (500, 137, 1, 500, 64)]
    for u, sim in zip(us, arx.simulate_batch(us)):
        assert np.array_equal(sim, arx.simulate(u))
        ref = scipy.signal.lfilter(np.r_[0.0, arx.b], np.r_[1.0, arx.c], u)
        np.testing.assert_allclose(sim, ref, rtol=0, atol=1e-10)


def test_compiled_free_run_is_the_python_loop_bit_for_bit():
    # the compiled loop (pipeline.hv.arx.free_run_columns) against ARX.simulate_python, the same recursion called from Python
    # at each sample: equal floats, for one trace, many side by side, and traces of different lengths
    arx = HumanTF(K=0.93, Tz=5.1, gamma=0.71, Tw=3.9, Td=0.47).discretise(0.1)
    rng = np.random.default_rng(3)
    us = [rng.normal(10, 3, n) for n in (1800, 1799, 2, 1800)] * 7
    assert all(np.array_equal(arx.simulate(u), arx.simulate_python(u)) for u in us[:4])
    assert all(np.array_equal(a, arx.simulate_python(u)) for a, u in zip(arx.simulate_many(us), us))


def test_step_response_matches_continuous_model():
    # Sampled step response of the Pade-delayed continuous system equals the ARX response (ZOH is exact for steps).
    import control

    arx = EQ11.discretise(0.1)
    t = np.arange(300) * 0.1
    _, y = control.step_response(EQ11.continuous(2), T=t)
    sim = arx.simulate(np.ones_like(t))
    np.testing.assert_allclose(sim, np.squeeze(y), atol=1e-9)


def test_arx_rejects_wrong_order():
    with pytest.raises(ValueError):
        ARX(c=(1.0, 2.0), b=(1.0, 2.0, 3.0, 4.0))
