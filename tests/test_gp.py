"""GP variants: recovery of a known function, eq. (10) targets, torch-free export."""

import numpy as np
import pandas as pd
import pytest
import scipy.signal

from pipeline import paper
from pipeline.gp.discrepancy import discrepancy_frame, training_arrays
from pipeline.gp.export import load_gpytorch, to_portable, torch_predict
from pipeline.gp.portable import PortableGP
from pipeline.gp.settings import GPVariant
from pipeline.gp.train import fit
from pipeline.hv.tf import HumanTF

PARAMS = {
    "exact": {"optimizer": "lbfgs", "lr": 1.0, "iterations": 20, "tolerance": 1e-7, "ard": False},
    "sparse": {"optimizer": "adam", "lr": 0.1, "iterations": 150, "tolerance": 1e-8, "ard": True, "num_inducing": 25},
    "svgp": {"lr": 0.05, "epochs": 150, "batch_size": 100, "ard": False, "num_inducing": 25},
}


def truth(a):
    return np.sin(a[:, 0] / 4.0) + 0.5 * np.cos(a[:, 1] / 5.0)


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(3)
    X = rng.uniform(0.0, 25.0, (300, 2))
    return X, truth(X) + 0.05 * rng.standard_normal(len(X))


@pytest.fixture(scope="module")
def trained(data):
    X, y = data
    return {v: fit(GPVariant.of(v, p), X, y, seed=0) for v, p in PARAMS.items()}


@pytest.mark.parametrize("variant,tol", [("exact", 0.03), ("sparse", 0.05), ("svgp", 0.10)])
def test_recovers_known_smooth_function(trained, data, variant, tol):
    r = trained[variant]
    a = np.random.default_rng(9).uniform(2.0, 23.0, (200, 2))
    mean, var = to_portable(variant, r.model, r.likelihood, data[0]).predict(a)
    err = np.sqrt(np.mean((mean - truth(a)) ** 2))
    assert err < tol, f"{variant}: RMSE {err:.4f} against the known function"
    assert np.all(var >= 0)
    assert r.likelihood.noise.item() == pytest.approx(0.05**2, rel=1.0)  # noise level found within a factor 2


@pytest.mark.parametrize("variant", ["exact", "sparse", "svgp"])
def test_numpy_predict_equals_gpytorch(trained, data, variant, tmp_path):
    X, _ = data
    r = trained[variant]
    gp = to_portable(variant, r.model, r.likelihood, X)
    gp.save(tmp_path)
    loaded = PortableGP.load(tmp_path)
    a = np.random.default_rng(5).uniform(-5.0, 30.0, (100, 2))
    m_ref, v_ref = torch_predict(r.model, r.likelihood, a)
    for g in (gp, loaded):
        m, v = g.predict(a)
        np.testing.assert_allclose(m, m_ref, rtol=0, atol=1e-8)
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-8)
        m_noisy, v_noisy = g.predict(a, include_noise=True)
        np.testing.assert_allclose(v_noisy - v, r.likelihood.noise.item(), atol=1e-12)
        np.testing.assert_allclose(g.mean(a), m, atol=1e-12)


def test_discrepancy_targets_match_independent_recomputation():
    arx = HumanTF(**paper.EQ11).discretise(paper.T)
    n = 60
    t = np.arange(n) * 0.1
    u = np.interp(t, [0, 2, 6], [0, 8, 8])
    y = 0.9 * u + 0.1 * np.sin(t)
    table = pd.DataFrame({"run_id": "r", "split": "train", "time": t, "v_leader": u, "v_follower": y, "valid": True})
    frame = discrepancy_frame(table, arx, subsample=5, offset=0)
    # independent: eq. (2) as a direct-form filter, d_j = y_j - v_ARX(j), a_{j-1} = (y_{j-1}, u_{j-1})
    v_arx = scipy.signal.lfilter(np.r_[0.0, arx.b], np.r_[1.0, arx.c], u)
    np.testing.assert_allclose(frame.d, (y - v_arx)[1:], atol=1e-10)
    np.testing.assert_allclose(frame.vh_prev, y[:-1])
    np.testing.assert_allclose(frame.vl_prev, u[:-1])
    X, d = training_arrays(frame)
    assert len(d) == len(range(0, n - 1, 5))
    np.testing.assert_allclose(d, (y - v_arx)[1:][::5], atol=1e-10)


def test_state_dict_round_trip(trained, data, tmp_path):
    import json

    import torch

    X, y = data
    r = trained["sparse"]
    gp = to_portable("sparse", r.model, r.likelihood, X)
    torch.save(r.model.state_dict(), tmp_path / "state_dict.pt")
    torch.save(r.likelihood.state_dict(), tmp_path / "likelihood_state_dict.pt")
    np.savez(tmp_path / "rebuild.npz", train_x=X, train_y=y, inducing=gp.Z)
    (tmp_path / "model.json").write_text(json.dumps({"variant": "sparse", "params": PARAMS["sparse"]}))
    model, lik = load_gpytorch(tmp_path)
    a = np.random.default_rng(2).uniform(0, 25, (20, 2))
    np.testing.assert_allclose(torch_predict(model, lik, a)[0], gp.predict(a)[0], atol=1e-8)


def test_svgp_device_param(data):
    """``device: cpu`` trains the same model as no device; a device torch cannot use is refused up front."""
    from pipeline.gp.train import device_of

    X, y = data
    p = dict(PARAMS["svgp"], epochs=5)
    a, b = fit(GPVariant.of("svgp", p), X, y, seed=0), fit(GPVariant.of("svgp", dict(p, device="cpu")), X, y, seed=0)
    assert a.losses == b.losses
    with pytest.raises(ValueError, match="not a torch device"):
        device_of(GPVariant.of("svgp", {"device": "gpu0"}))
    import torch
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="sees no CUDA GPU"):
            device_of(GPVariant.of("svgp", {"device": "cuda"}))


@pytest.mark.parametrize("form", ["exact", "sparse"])
def test_rowwise_variance_is_each_row_alone_bit_for_bit(form):
    """A lockstep batch's variances equal each state's own (the plant asks for ``rowwise``), and the batched
    form agrees with them to rounding."""
    from helpers import make_exact_gp, make_gp

    gp = make_exact_gp() if form == "exact" else make_gp()
    X = np.random.default_rng(5).uniform(0.0, 30.0, (7, 2))
    mean, var = gp.predict(X, rowwise=True)
    for i in range(len(X)):
        m1, v1 = gp.predict(X[i:i + 1])
        assert mean[i] == m1[0] and var[i] == v1[0]
    np.testing.assert_allclose(gp.predict(X)[1], var, rtol=1e-12, atol=1e-14)
