"""A degenerate GP fit is noticed and refitted within bounds; a sound one is left alone, bit for bit."""

import numpy as np
import pytest
import torch
import yaml
from helpers import REPO

from pipeline.gp.health import bounds, check, resolution
from pipeline.gp.settings import GPVariant, HealthLimits
from pipeline.gp.train import fit, hyperparameters

PARAMS = yaml.safe_load((REPO / "params.yaml").read_text())
HEALTH = HealthLimits.of(PARAMS["gp"]["health"])


def trend():
    """A linear trend along a trajectory, noise sd 0.3.  An SE kernel reproduces a straight line only in the
    limit of an infinite lengthscale with an outputscale growing as its square: the likelihood's optimum is
    at infinity along that ridge (the degenerate optimum), and L-BFGS walks up it."""
    t = np.linspace(0.0, 1.0, 200)
    X = np.c_[10 + 5 * t, 12 + 5 * t]
    return X, 5 * t + 0.3 * np.random.default_rng(0).normal(size=t.size)


def test_resolution_and_the_ratios_against_closed_forms():
    X = np.c_[np.arange(10) * 0.3, np.arange(10) * 0.4]          # steps of length 0.5
    y = np.r_[np.zeros(5), 2 * np.ones(5)]                          # variance 1
    assert resolution(X) == pytest.approx(0.5)
    h = check({"outputscale": 12.0, "lengthscale": [0.4, 3.0], "noise": 0.005}, X, y)
    assert h.flags == ["outputscale", "lengthscale", "noise"]
    assert h.values["outputscale_ratio"] == pytest.approx(12.0)
    assert h.values["noise_ratio"] == pytest.approx(0.005)
    assert check({"outputscale": 9.0, "lengthscale": 0.6, "noise": 0.02}, X, y).flags == []
    b = bounds(X, y)
    assert check({"outputscale": b["outputscale"], "lengthscale": b["lengthscale"], "noise": b["noise"]}, X, y).flags == []


def test_a_linear_trend_degenerates_today_and_the_refit_does_not():
    X, y = trend()
    p = PARAMS["gp"]["exact"]
    today = fit(GPVariant.of("exact", p), X, y, seed=0)
    hp = hyperparameters(today.model, today.likelihood)
    assert check(hp, X, y, HEALTH).flags == ["outputscale"]
    assert hp["outputscale"] > 20 * np.var(y) and hp["lengthscale"][0] > 20    # walking up the ridge
    res = fit(GPVariant.of("exact", p, health=HEALTH), X, y, seed=0)
    assert res.health["first"]["flags"] == ["outputscale"] and res.health["refit"]
    assert res.health["degenerate"] is False
    new = hyperparameters(res.model, res.likelihood)
    assert new["outputscale"] <= HEALTH.max_outputscale_ratio * np.var(y)
    # held to the bound it still fits the line: one-step predictions at the training inputs within the noise
    res.model.eval()
    with torch.no_grad():
        mean = res.model(torch.tensor(X)).mean.numpy()
    t = np.linspace(0.0, 1.0, 200)
    assert np.sqrt(np.mean((mean - 5 * t) ** 2)) < 0.1
    assert abs(new["noise"] - 0.09) < 0.03                          # the noise it was made with, 0.3^2


@pytest.mark.parametrize("variant", ["exact", "sparse", "svgp"])
def test_a_sound_fit_is_returned_bit_for_bit(variant):
    X, _ = trend()
    y = np.sin(X[:, 0]) + 0.3 * np.random.default_rng(1).normal(size=len(X))
    p = PARAMS["gp"][variant]
    plain, checked = fit(GPVariant.of(variant, p), X, y, seed=0), fit(GPVariant.of(variant, p, health=HEALTH), X, y, seed=0)
    assert checked.health["degenerate"] is False and checked.health["refit"] is False
    a, b = plain.model.state_dict(), checked.model.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.g1
def test_g1s_sparse_fit_is_not_flagged(g1):
    from pipeline import paper
    from pipeline.data.tidy import load_runs
    from pipeline.gp.discrepancy import discrepancy_frame, training_arrays
    from pipeline.hv.tf import HumanTF
    from helpers import G1_QUALITY as QUALITY, G1_TEST as TEST, G1_TRAIN as TRAIN

    table = load_runs([{"path": str(g1)}], dt=0.1, max_gap=1.0, quality_params=QUALITY, train=TRAIN, test=TEST)[0]
    frame = discrepancy_frame(table, HumanTF(**paper.EQ11).discretise(paper.T), subsample=PARAMS["gp_data"]["subsample"], offset=PARAMS["gp_data"]["offset"])
    X, y = training_arrays(frame)
    res = fit(GPVariant.of("sparse", PARAMS["gp"]["sparse"], health=HEALTH), X, y, seed=PARAMS["seed"])
    assert res.health["first"]["flags"] == [] and not res.health["refit"], res.health


# -- the variant chosen on drivers it was not conditioned on (pipeline/gp/grouped.py) --------------------

def trained(variant, X, y):
    from pipeline.gp.export import to_portable

    p = dict(PARAMS["gp"][variant], num_inducing=15) if variant != "exact" else PARAMS["gp"]["exact"]
    res = fit(GPVariant.of(variant, p), X, y, seed=0)
    return res, to_portable(variant, res.model, res.likelihood, X)


@pytest.mark.parametrize("variant", ["exact", "sparse"])
def test_conditioning_on_every_row_reproduces_the_trained_models_prediction(variant):
    """The grouped score's predictor (numpy) against gpytorch's, through the exported model, on the same rows."""
    from pipeline.gp.grouped import condition

    X, _ = trend()
    y = np.sin(X[:, 0]) + 0.3 * np.random.default_rng(2).normal(size=len(X))
    res, gp = trained(variant, X, y)
    Xs = X[::7] + 0.05
    mean, var = condition(variant, hyperparameters(res.model, res.likelihood), X, y, Xs,
                          None if variant == "exact" else gp.Z)
    ref_mean, ref_var = gp.predict(Xs)
    np.testing.assert_allclose(mean, ref_mean, atol=1e-6)
    np.testing.assert_allclose(var, ref_var + gp.noise, rtol=1e-4, atol=1e-6)


def drivers_with_own_quirks():
    """Four drivers share a smooth response; each adds a quirk of its own at a few states (short bumps)."""
    rng = np.random.default_rng(3)
    X, y, g = [], [], []
    for d in range(4):
        t = np.linspace(0, 1, 120)
        x = np.c_[5 + 20 * t, 6 + 20 * t + 0.5 * np.sin(9 * t + d)]
        quirk = 1.5 * np.sin(6.0 * x[:, 0] + 2.1 * d)
        X.append(x)
        y.append(0.05 * x[:, 0] + quirk + 0.05 * rng.normal(size=t.size))
        g += [f"d{d}"] * t.size
    return np.vstack(X), np.concatenate(y), np.array(g)


def test_auto_picks_the_variant_that_predicts_other_drivers():
    """A short lengthscale fits every driver's quirks (best on its own drivers), a long one their shared response
    (best on a driver it has not seen): the grouped score ranks the second first, the in-sample error the first."""
    from pipeline.gp.grouped import choose, condition, grouped_scores

    X, y, g = drivers_with_own_quirks()
    short = {"outputscale": 1.2, "lengthscale": [0.3], "noise": 0.003, "mean_constant": float(np.mean(y))}
    long = {"outputscale": 1.5, "lengthscale": [8.0], "noise": 1.1, "mean_constant": float(np.mean(y))}
    in_sample = {k: np.sqrt(np.mean((condition("exact", hp, X, y, X)[0] - y) ** 2)) for k, hp in
                 (("short", short), ("long", long))}
    assert in_sample["short"] < in_sample["long"]
    scores = {"short": grouped_scores("exact", short, X, y, g), "long": grouped_scores("exact", long, X, y, g)}
    assert scores["long"]["folds"] == 4 and scores["long"]["rmse"] < scores["short"]["rmse"]
    assert choose(scores)["variant"] == "long"
    picked = choose(scores, degenerate={"long": True})
    assert picked["variant"] == "short" and picked["excluded"] == ["long"]
    unscored = choose({**scores, "huge": {"rmse": None, "nlpd": None}})   # an exact GP too large to score per fold
    assert unscored["variant"] == "long" and unscored["excluded"] == ["huge"]
    # k folds of whole drivers: no driver in two folds
    two = grouped_scores("exact", long, X, y, g, k=2)
    assert two["folds"] == 2 and sum(f["n"] for f in two["per_fold"].values()) == len(y)


def test_auto_resolves_to_gp_metrics_choice(tmp_path, monkeypatch):
    import json

    from pipeline.common.errors import PipelineError
    from pipeline.study import artifacts

    monkeypatch.setattr(artifacts, "GP_CHOICE", tmp_path / "gp_choice.json")
    assert artifacts.resolve_gp("exact") == "exact"
    from pipeline.study.control import ClosedLoop

    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["mpc"].update(controller_gp="auto", plant_gp="auto")
    assert ClosedLoop.from_params(params).plant_gp == "auto"   # a stage that loads no GP never needs the choice
    with pytest.raises(PipelineError, match="gp_metrics"):
        artifacts.resolve_gp("auto", "mpc.plant_gp")
    (tmp_path / "gp_choice.json").write_text(json.dumps({"variant": "svgp"}))
    assert artifacts.resolve_gp("auto") == "svgp"


def test_a_line_search_that_meets_a_nan_keeps_the_best_point_it_evaluated_and_is_refitted(monkeypatch, caplog):
    # L-BFGS's line search can propose hyperparameters where the kernel matrix is NaN (the large set's
    # lodo_gap/D074 plant met one in its first step: a traceback and no models).  Here the objective raises
    # gpytorch's NanError once, at its sixth evaluation; training must end at the lowest loss evaluated before
    # (recomputed independently below), and with the health check that stopped fit is refitted within bounds
    from linear_operator.utils.errors import NanError

    from pipeline.gp import optimise as train   # the objective the training loop builds

    X, _ = trend()
    y = np.sin(X[:, 0]) + 0.3 * np.random.default_rng(1).normal(size=len(X))
    real = train.objective
    seen = []                               # (loss, the model's raw parameters) at every evaluation

    def failing(variant, model, likelihood, n):
        mll = real(variant, model, likelihood, n)

        def evaluate(output, target):
            if len(seen) == 5 and not failing.raised:
                failing.raised = True
                raise NanError("cholesky_cpu: 4 of 4 elements of the torch.Size([2, 2]) tensor are NaN.")
            value = mll(output, target)
            seen.append((-float(value.detach()), [q.detach().clone() for q in model.parameters()]))
            return value
        return evaluate

    p = dict(PARAMS["gp"]["exact"], iterations=50, tolerance=0.0)
    monkeypatch.setattr(train, "objective", failing)
    failing.raised = False
    res = fit(GPVariant.of("exact", p), X, y, seed=0)
    assert "NanError" in res.stopped and not res.converged
    best_loss, best_params = min(seen, key=lambda s: s[0])
    assert all(torch.equal(a, b) for a, b in zip(res.model.parameters(), best_params))
    failing.raised, seen[:] = False, []
    caplog.clear()
    with caplog.at_level("WARNING", logger="pipeline.gp.train"):
        checked = fit(GPVariant.of("exact", p, health=HEALTH), X, y, seed=0, where="plant_models lodo/D9/plant")
    assert "NanError" in checked.health["first_stopped"] and checked.health["refit"] and checked.stopped is None
    assert [r.getMessage().split(":")[0] for r in caplog.records] == ["plant_models lodo/D9/plant"]
    monkeypatch.setattr(train, "objective", real)
    res.model.train()
    res.likelihood.train()
    again = -float(real("exact", res.model, res.likelihood, len(y))(res.model(torch.tensor(X)), torch.tensor(y)))
    assert again == pytest.approx(best_loss, rel=1e-12) and res.losses[-1] == best_loss
