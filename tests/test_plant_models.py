"""plant_models' training tasks: the same models in this process and on worker processes, bit for bit."""

import numpy as np
import pytest

from pipeline.common import config
from pipeline.common.pool import map_unordered
from pipeline.stages.plant_models import Job, train_job
from conftest import five_drivers


@pytest.mark.slow
def test_plant_and_controller_tasks_on_workers_equal_the_serial_ones():
    params = config.load_params()
    params["gp"]["exact"] = dict(params["gp"]["exact"], iterations=5)
    params["gp"]["sparse"] = dict(params["gp"]["sparse"], iterations=40, num_inducing=20)
    params["montecarlo"]["plant_gp"] = dict(params["montecarlo"]["plant_gp"], spacing=0.5)
    runs = five_drivers().assign(split="train")
    jobs = [Job("lodo/D0/plant", runs[runs.driver == "D0"], "paper", "exact", True, params),
            Job("lodo/D1/plant", runs[runs.driver == "D1"], "paper", "exact", True, params),
            Job("lodo/D0/controller", runs[runs.driver != "D0"], "paper", "sparse", True, params)]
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
