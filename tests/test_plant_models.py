"""plant_models' training tasks: the same models in this process and on worker processes, bit for bit; the own
plant's GP, reused from train_gp, is the one its task would train."""

import numpy as np
import pytest

from pipeline.common import config
from pipeline.common.pool import map_unordered
from pipeline.gp.settings import GPVariant
from pipeline.study.gp_training import discrepancies, train_job
from pipeline.study.plant_jobs import Job, Training, Warm
from helpers import five_drivers


def job(name, runs, source, variant, all_splits, params, warm=None):
    """A plant_models task as the stage builds it from ``params``."""
    return Job(name, runs, source, GPVariant.from_params(params, variant), all_splits, Training.from_params(params),
               warm=warm)


@pytest.mark.slow
def test_plant_and_controller_tasks_on_workers_equal_the_serial_ones():
    params = config.load_params()
    params["gp"]["exact"] = dict(params["gp"]["exact"], iterations=5)
    params["gp"]["sparse"] = dict(params["gp"]["sparse"], iterations=40, num_inducing=20)
    params["montecarlo"]["plant_gp"] = dict(params["montecarlo"]["plant_gp"], spacing=0.5)
    runs = five_drivers().assign(split="train")
    jobs = [job("lodo/D0/plant", runs[runs.driver == "D0"], "paper", "exact", True, params),
            job("lodo/D1/plant", runs[runs.driver == "D1"], "paper", "exact", True, params),
            job("lodo/D0/controller", runs[runs.driver != "D0"], "paper", "sparse", True, params)]
    serial = dict(map_unordered(train_job, jobs, 1))
    parallel = dict(map_unordered(train_job, jobs, 2))
    for n, name in enumerate(j.name for j in jobs):
        a, b = serial[n], parallel[n]
        for key in ("Z", "w", "lengthscale", "L", "A"):
            x, y = getattr(a["gp"], key), getattr(b["gp"], key)
            assert (x is None) == (y is None), (name, key)
            if x is not None:
                np.testing.assert_array_equal(x, y, err_msg=f"{name} {key}")
        assert a["gp"].noise == b["gp"].noise
        if name.endswith("/controller"):
            assert a["ar1"] == b["ar1"] and "grid" not in a
        else:
            np.testing.assert_array_equal(a["grid"][0].table[0], b["grid"][0].table[0])
            assert a["grid"][1] == b["grid"][1] and a["grid"][0].gp is None   # the table alone is the plant


def test_the_own_plant_reuses_train_gps_gp_which_is_the_one_plant_models_would_train(small_study, monkeypatch):
    # the `own` plant's human is models/gp/<mpc.plant_gp> as train_gp exported it, not a second training in
    # plant_models: that GP must be the one plant_models' own task would train for the same human (the train
    # runs against hv_model.arx_source), bit for bit.  On the same number of torch threads: train_gp takes
    # the machine's, plant_models' tasks one, and two threads move the fit by about 1e-13 (measured here)
    import copy

    import pandas as pd
    import torch

    from pipeline.stages import train_gp
    from pipeline.study.artifacts import load_gp

    work, params = small_study
    params = copy.deepcopy(params)
    params["gp"]["exact"].update(max_points=400, iterations=6)
    params["gp"]["latency_repeats"] = 2
    params["montecarlo"]["plant_gp"] = dict(params["montecarlo"]["plant_gp"], form="exact")
    monkeypatch.chdir(work)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{work / 'mlflow.db'}")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)    # as plant_models' tasks train
    try:
        train_gp.main(params, "exact")
    finally:
        torch.set_num_threads(threads)
    reused = load_gp("exact")
    runs = pd.read_parquet(config.RUNS)
    fresh = train_job(job("own", runs, params["hv_model"]["arx_source"], "exact", False, params))["gp"]
    for key in ("Z", "w", "lengthscale", "L", "A"):
        x, y = getattr(reused, key), getattr(fresh, key)
        assert (x is None) == (y is None), key
        if x is not None:
            assert x.shape == y.shape and np.array_equal(x, y), key
    for key in ("noise", "outputscale", "mean_constant", "jitter"):
        assert getattr(reused, key) == getattr(fresh, key), key


@pytest.mark.slow
def test_a_warm_started_plant_ends_at_the_cold_fits_optimum_in_fewer_evaluations():
    # a driver's plant started at the pooled plant's hyperparameters (montecarlo.mismatch_gp.warm_plants), with
    # the gradient stopping rule, against the same fit from gp.exact.init: the same optimum (the negative log
    # marginal likelihood within 1e-6, relative; the hyperparameters within 0.5 %) in fewer evaluations
    from pipeline.gp.discrepancy import training_arrays
    from pipeline.gp.marginal import ExactObjective

    params = config.load_params()
    params["montecarlo"]["plant_gp"] = dict(params["montecarlo"]["plant_gp"], form="exact")
    runs = five_drivers().assign(split="train")
    pooled = train_job(job("fitted_tf", runs, "paper", "exact", False, params))
    mine = runs[runs.driver == "D0"]
    cold = train_job(job("lodo/D0/plant", mine, "paper", "exact", True, params))
    warm = train_job(job("lodo/D0/plant", mine, "paper", "exact", True, params,
                         warm=Warm.of("fitted_tf", pooled["gp"], params["gp"]["exact"]["iterations"], 1e-5)))
    X, y = training_arrays(discrepancies(mine, "paper", Training.from_params(params), True))
    objective = ExactObjective(X, y)

    def nlml(gp):
        assert np.array_equal(gp.Z, X)
        return -objective.value_and_gradient(gp.outputscale, gp.lengthscale[:1], gp.noise, gp.mean_constant)[0]

    assert nlml(warm["gp"]) == pytest.approx(nlml(cold["gp"]), rel=1e-6)
    for key in ("outputscale", "noise"):
        assert getattr(warm["gp"], key) == pytest.approx(getattr(cold["gp"], key), rel=5e-3)
    assert warm["gp"].lengthscale[0] == pytest.approx(cold["gp"].lengthscale[0], rel=5e-3)
    assert warm["evaluations"] < cold["evaluations"]


def test_a_kfold_controller_takes_every_step_the_loss_rule_would_have_cut_short():
    # a k-fold controller's warm start (every_step) runs all its Adam steps; the same start without it stops on the
    # loss's change (gp.sparse.tolerance, made coarse here so that it fires), as the folds did on the 100-driver set
    params = config.load_params()
    params["gp"]["sparse"] = dict(params["gp"]["sparse"], iterations=40, num_inducing=20, tolerance=1e-3)
    runs = five_drivers().assign(split="train")
    pooled = train_job(job("own_gap/controller", runs, "paper", "sparse", False, params))["gp"]
    fold = runs[runs.driver != "D0"]
    cut = train_job(job("lodo/D0/controller", fold, "paper", "sparse", True, params, warm=Warm.of("pooled", pooled, 30)))
    full = train_job(job("lodo/D0/controller", fold, "paper", "sparse", True, params,
                         warm=Warm.of("pooled", pooled, 30, every_step=True)))
    assert cut["evaluations"] < 30
    assert full["evaluations"] == 30
