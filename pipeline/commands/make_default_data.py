"""Command ``make-default-data``: write data_raw/default_drivers.mat with the driver simulator.

The shipped default dataset is the output of this command with the
``simulator`` section of params.yaml; it is committed so that the pipeline
runs offline.  Runs are named like G1's (``logdata{S}_{D}``).  It also writes
``examples/driver_30hz.csv``, one more driver logged at 30 Hz in km/h with its
own column names, for trying ``add-dataset``.

``make-default-data --large`` writes instead the large study set of
``simulator.large`` (100 drivers x 3 scenarios x 180 s at 10 Hz, drivers
``D000``...; about 100,000 GP training points at the default subsampling) to
``data_raw/large_drivers.mat`` (not committed), the data of ``data.dataset: large``.
"""

from pathlib import Path

import numpy as np
import scipy.io

from pipeline.common import config
from pipeline.common.atomic import atomic_path
from pipeline.hv.simulator import G1_LIKE_PROFILES, DriverModel, simulate_run
from pipeline.hv.spacing import Spacing
from pipeline.hv.tf import HumanTF

TARGET = Path("data_raw/default_drivers.mat")
LARGE = Path("data_raw/large_drivers.mat")
EXAMPLE = Path("examples/driver_30hz.csv")


def driver_model(p):
    """The :class:`DriverModel` described by a ``simulator`` params section."""
    return DriverModel(
        tf=HumanTF(**p["tf"]), param_cv=p["param_cv"], td_sd=p["td_sd"], distraction_rate=p["distraction_rate"],
        distraction_duration=tuple(p["distraction_duration"]), distraction_delay=tuple(p["distraction_delay"]),
        disturbance_sd=p["disturbance_sd"], disturbance_tau=p["disturbance_tau"], noise_sd=p["noise_sd"])


def driver_spacing(p, i):
    """Driver ``i``'s response to the gap: each gain uniform in its ``simulator.spacing`` range.

    Drawn from its own stream (``[seed, 22, i]``), so the runs' streams are those of
    the velocity-only simulator; ``spacing: null`` gives no response (``None``).
    """
    ranges = p.get("spacing")
    if not ranges:
        return None
    rng = np.random.default_rng(np.random.SeedSequence([p["seed"], 22, i]))
    return Spacing(**{n: float(rng.uniform(*ranges[n])) for n in Spacing.NAMES})


def simulate_dataset(p):
    """``{variable name: log array}``, ``{variable name: drawn HumanTF}`` and ``{driver: Spacing or None}``."""
    model = driver_model(p)
    ss = np.random.SeedSequence(p["seed"])
    logs, truth = {}, {}
    spacing = {d: driver_spacing(p, i) for i, d in enumerate(p["drivers"])}
    names = [(s, d) for s in p["scenarios"] for d in p["drivers"]]
    for (s, d), child in zip(names, ss.spawn(len(names))):
        log, drv = simulate_run(G1_LIKE_PROFILES[int(s)], model, np.random.default_rng(child), duration=p["duration"],
                                spacing=spacing[d])
        logs[f"logdata{s}_{d}"] = log
        truth[f"logdata{s}_{d}"] = drv
    return logs, truth, spacing


def example_30hz(p):
    """A 30 Hz log of one more simulated driver in km/h with its own column names (for add-dataset)."""
    import pandas as pd

    rng = np.random.default_rng(np.random.SeedSequence([p["seed"], 30]))
    log, _ = simulate_run(G1_LIKE_PROFILES[2], driver_model(p), rng, duration=p["duration"], log_dt=1 / 30,
                          clock_jitter=0.002, spacing=driver_spacing(p, len(p["drivers"])))
    return pd.DataFrame({"t_s": log[:, 0], "lead_kmh": log[:, 4] * 3.6, "own_kmh": log[:, 7] * 3.6})


def large_section(p):
    """The ``simulator`` section with ``large``'s driver count and seed: drivers ``D000``, ``D001``, ..."""
    large = p["large"]
    return {**p, "drivers": [f"D{i:03d}" for i in range(int(large["drivers"]))], "seed": large["seed"]}


def main(params, target=TARGET, example=EXAMPLE, large=False):
    p = config.section(params, "simulator")
    if large:
        logs, _, _ = simulate_dataset(large_section(p))
        with atomic_path(LARGE if target == TARGET else target) as tmp:
            with open(tmp, "wb") as f:
                scipy.io.savemat(f, logs, do_compression=True)
        return LARGE if target == TARGET else target
    logs, _, _ = simulate_dataset(p)
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as f:
            scipy.io.savemat(f, logs, do_compression=True)
    with atomic_path(example) as tmp:
        example_30hz(p).to_csv(tmp, index=False, float_format="%.4f")
    return target
