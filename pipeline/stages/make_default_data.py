"""Command ``make-default-data``: write data_raw/default_drivers.mat with the driver simulator.

The shipped default dataset is the output of this command with the
``simulator`` section of params.yaml; it is committed so that the pipeline
runs offline.  Runs are named like G1's (``logdata{S}_{D}``).
"""

from pathlib import Path

import numpy as np
import scipy.io

from pipeline import config
from pipeline.atomic import atomic_path
from pipeline.hv.simulator import G1_LIKE_PROFILES, DriverModel, simulate_run
from pipeline.hv.tf import HumanTF

TARGET = Path("data_raw/default_drivers.mat")


def driver_model(p):
    """The :class:`DriverModel` described by a ``simulator`` params section."""
    return DriverModel(
        tf=HumanTF(**p["tf"]), param_cv=p["param_cv"], td_sd=p["td_sd"], distraction_rate=p["distraction_rate"],
        distraction_duration=tuple(p["distraction_duration"]), distraction_delay=tuple(p["distraction_delay"]),
        disturbance_sd=p["disturbance_sd"], disturbance_tau=p["disturbance_tau"], noise_sd=p["noise_sd"])


def simulate_dataset(p):
    """``{variable name: log array}`` and ``{variable name: drawn HumanTF}`` for every run."""
    model = driver_model(p)
    ss = np.random.SeedSequence(p["seed"])
    logs, truth = {}, {}
    names = [(s, d) for s in p["scenarios"] for d in p["drivers"]]
    for (s, d), child in zip(names, ss.spawn(len(names))):
        log, drv = simulate_run(G1_LIKE_PROFILES[int(s)], model, np.random.default_rng(child), duration=p["duration"])
        logs[f"logdata{s}_{d}"] = log
        truth[f"logdata{s}_{d}"] = drv
    return logs, truth


def main(params, target=TARGET):
    logs, _ = simulate_dataset(config.section(params, "simulator"))
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as f:
            scipy.io.savemat(f, logs, do_compression=True)
    return target
