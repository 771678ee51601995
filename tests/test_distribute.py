"""Monte-Carlo tasks in this process, in loky workers and on a real Dask cluster; the streamed many-rollout path."""

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.montecarlo import memory as mc_memory
from pipeline.montecarlo import tasks as distribute
from pipeline.montecarlo.backends import execute
from pipeline.montecarlo.collector import Collector, PERCENTILES, run_collect
from pipeline.gp.grid import tabulate
from pipeline.mpc.settings import Settings
from pipeline.montecarlo.plants import HVModel
from helpers import ARX, make_exact_gp
from helpers import make_gp

BRAKING = ((0.0, 20.0), (2.0, 10.0))


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """A controller model (sparse-form GP) and a plant model (exact GP with its grid) on disk, as plant_models writes."""
    d = tmp_path_factory.mktemp("models")
    ctrl_dir, plant_dir = d / "controller", d / "plant"
    ctrl_dir.mkdir()
    plant_dir.mkdir()
    make_gp().save(ctrl_dir)
    exact = make_exact_gp()
    exact.save(plant_dir)
    tabulate(exact, spacing=0.5, margin=2.0)[0].save(plant_dir / "grid.npz")
    return (HVModel("ctrl", ARX.c, ARX.b, str(ctrl_dir)),
            HVModel("plant", ARX.c, ARX.b, str(plant_dir), str(plant_dir / "grid.npz")))


def tasks_of(models, controller="gp", count=8, chunk=3, duration=3.0):
    cm, pm = models
    return [distribute.Task("braking", "own", controller, Settings(), cm, pm, BRAKING, duration, 20.0, 1.0, 0.9, True,
                            0, part) for part in distribute.chunked(list(range(count)), chunk)]


def gather(tasks, **kw):
    out = {}

    def keep(n, res):
        for k, i in enumerate(res.indices):
            out[int(i)] = ({key: v[k] for key, v in res.summary.items()}, res.gaps[k])

    execute(tasks, on_result=keep, **kw)
    return out


def assert_same(a, b):
    assert sorted(a) == sorted(b)
    for i in a:
        assert a[i][0] == b[i][0], i
        np.testing.assert_array_equal(a[i][1], b[i][1])


@pytest.mark.slow
def test_dask_local_cluster_gives_the_rollouts_of_loky_and_of_this_process(models):
    dask_distributed = pytest.importorskip("dask.distributed")
    tasks = tasks_of(models)
    here = gather(tasks, workers=1)
    loky = gather(tasks, workers=2, backend="loky")
    with dask_distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with dask_distributed.Client(cl.scheduler_address) as client:
            pids = set(client.run(lambda: __import__("os").getpid()).values())
        dask = gather(tasks, workers=2, backend="dask", scheduler=cl.scheduler_address)
    assert len(pids) == 2 and __import__("os").getpid() not in pids     # separate worker processes
    assert_same(here, loky)
    assert_same(here, dask)
    # and other chunks give the same rollouts too
    assert_same(here, gather(tasks_of(models, chunk=8), workers=1))


def test_streamed_path_rows_and_percentiles_equal_the_direct_computation(models, tmp_path):
    # the many-rollout path of bench_scale on a small setting: rows streamed to Parquet in task order, percentiles
    # from memory-mapped traces read in blocks, the scratch deleted
    tasks = tasks_of(models, controller="nominal", count=40, chunk=7, duration=2.0)
    steps = 20
    traces = {}

    def keep(n, res):
        for k, i in enumerate(res.indices):
            traces[int(i)] = res.gaps[k]

    execute(tasks, workers=1, on_result=keep)
    c = run_collect(tasks, tmp_path / "rows.parquet", steps, workers=1)
    frame, pct, memory = c.frame, c.percentiles, c.memory
    rows = pd.read_parquet(tmp_path / "rows.parquet")
    assert len(rows) == 40 and list(rows.rollout) == list(range(40))
    assert np.array_equal(rows.min_gap.to_numpy(), frame.min_gap.to_numpy())
    direct = np.percentile(np.stack([traces[i] for i in range(40)]).astype(float), PERCENTILES, axis=0)
    (q,) = pct.values()
    np.testing.assert_array_equal(q, direct)
    assert memory["main_maxrss_kb"] > 0
    # block-wise percentiles: a block of one step gives the same numbers
    sizes = {tasks[0].config: 40}
    with Collector(tmp_path / "again.parquet", sizes, steps) as col:
        for n, t in enumerate(tasks):
            col.add(len(tasks) - 1 - n, tasks[len(tasks) - 1 - n], distribute.run_task(tasks[len(tasks) - 1 - n]))
        np.testing.assert_array_equal(col.percentiles(block_bytes=1)[tasks[0].config], direct)
        scratch = col.scratch
        assert scratch.exists()
    assert not scratch.exists()
    again = pd.read_parquet(tmp_path / "again.parquet")          # results added in reverse order: same file content
    pd.testing.assert_frame_equal(again, rows)


def test_task_config_and_chunks():
    t = distribute.Task("s", "p", "gp", Settings(p_def=0.9), None, None, (), 1.0, 20.0, 0.0, 0.0, True, 0, (0,))
    assert t.config == ("s", "p", "gp", 0.9)
    assert distribute.chunked(list(range(7)), 3) == [(0, 1, 2), (3, 4, 5), (6,)]
    assert dataclasses.replace(t, indices=(1, 2)).config == t.config


def test_calibration_sums_do_not_depend_on_the_order_results_arrive(models, tmp_path):
    tasks = [dataclasses.replace(t, calibrate=True) for t in tasks_of(models, count=9, chunk=2, duration=2.0)]
    results = [distribute.run_task(t) for t in tasks]
    sums = []
    for order in (range(len(tasks)), reversed(range(len(tasks))), [2, 0, 4, 1, 3]):
        with Collector(tmp_path / "rows.parquet", {tasks[0].config: 9}, 20) as col:
            for n in order:
                col.add(n, tasks[n], results[n])
            sums.append(col.calibration[tasks[0].config])
    assert sums[0].shape[0] >= 3 and sums[0][0].sum() > 0
    for s in sums[1:]:
        assert np.array_equal(s, sums[0])   # bit for bit: summed in task order whatever the arrival order


def _mc(**montecarlo):
    """The repository's params with ``montecarlo`` entries replaced, as MonteCarlo settings."""
    from pipeline.common import config
    from pipeline.montecarlo.settings import MonteCarlo
    params = config.load_params(Path(__file__).resolve().parents[1] / "params.yaml")
    params["montecarlo"].update(montecarlo)
    return MonteCarlo.from_params(params)


@pytest.mark.parametrize("value, expected", [(35.0, 35.0), (30, 30.0), (None, np.inf)])
def test_hv_speed_limit_of_the_params(value, expected):
    from pipeline.montecarlo import plants
    assert plants.hv_speed_limit(_mc(hv_speed_limit=value)) == expected
    assert plants.hv_speed_limit(_mc(hv_speed_limit=35.0), value) == expected   # an override wins


@pytest.mark.parametrize("value", [0.0, -3.0, "fast", [35.0]])
def test_bad_hv_speed_limit_is_a_one_line_params_error(value):
    from pipeline.montecarlo import plants
    from pipeline.common.errors import PipelineError
    with pytest.raises(PipelineError, match=r"^params.yaml: montecarlo.hv_speed_limit = .*; needs a speed") as e:
        _mc(hv_speed_limit=value)
    assert "\n" not in str(e.value)
    with pytest.raises(PipelineError, match=r"^params.yaml: montecarlo.hv_speed_limit = .*; needs a speed"):
        plants.hv_speed_limit(_mc(), value)   # an override is checked too


def test_worker_memory_counts_each_model_once_and_a_narrow_grid_with_its_gp(models, tmp_path):
    """Eight tasks over one controller and one plant: the two GPs and the plant's table, each counted once."""
    import json
    from pathlib import Path

    from pipeline.gp import memory
    cm, pm = models
    tasks = tasks_of(models, count=8, chunk=1)
    per, n_held = mc_memory.worker_bytes(tasks)

    def exported(model):
        meta = json.loads((Path(model.gp_dir) / "portable.json").read_text())
        return memory.exported_bytes(meta["variant"], meta["n_support"], m=meta["n_support"])
    grid_file = Path(pm.grid).stat().st_size          # margin 2 < 8: the worker keeps the table and the exact GP
    assert n_held == 3
    assert per == memory.PROCESS_BYTES + 2 * grid_file + exported(pm) + exported(cm)
    wide = tmp_path / "wide.npz"
    tabulate(make_exact_gp(), spacing=0.5, margin=8.0)[0].save(wide)
    per_wide, n_wide = mc_memory.worker_bytes([dataclasses.replace(t, plant_model=dataclasses.replace(
        pm, grid=str(wide))) for t in tasks])
    assert n_wide == 2 and per_wide == memory.PROCESS_BYTES + 2 * wide.stat().st_size + exported(cm)


_HELD = []   # what a task keeps in its worker, as a Monte-Carlo worker keeps its plants


def _grow_and_report(n):
    """Keep 320 MB more in this worker, wait past loky's 1 s leak check, return the worker's pid."""
    import os
    import time

    _HELD.append(np.ones(40_000_000))
    time.sleep(1.2)
    return os.getpid()


@pytest.mark.slow
def test_a_worker_that_keeps_its_cache_is_not_restarted():
    # loky restarts a worker that grew by 300 MB after its first task (a leak guard) and, with it, drops
    # the worker's cache (a worker's second task grows it by 320 MB: without keep_workers a third worker
    # starts); map_unordered's workers keep it: two workers, six tasks, two processes
    from pipeline.common.pool import map_unordered

    pids = [pid for _, pid in map_unordered(_grow_and_report, range(6), 2)]
    assert len(pids) == 6 and len(set(pids)) == 2, pids


@pytest.fixture(scope="module")
def two_drivers(tmp_path_factory, models):
    """Two drivers' plants facing one controller (a k-fold's): other ARX coefficients, GP, noise and grid each,
    and the same two as humans who answer the gap (their own spacing inputs)."""
    from pipeline.gp.portable import PortableGP
    from pipeline.hv.spacing import HumanModel, Spacing
    from pipeline.hv.tf import HumanTF
    import pipeline.paper as paper

    cm, pm = models
    d = tmp_path_factory.mktemp("second")
    base = make_exact_gp(seed=5)
    noise = 0.35
    dz = (base.Z[:, None, :] - base.Z[None, :, :]) / base.lengthscale
    L = np.linalg.cholesky(base.outputscale * np.exp(-0.5 * (dz**2).sum(-1)) + noise * np.eye(len(base.Z)))
    other = PortableGP("exact", Z=base.Z, w=base.w, mean_constant=-0.1, outputscale=base.outputscale,
                       lengthscale=base.lengthscale, noise=noise, L=L)
    other.save(d)
    tabulate(other, spacing=0.5, margin=2.0)[0].save(d / "grid.npz")
    tf = HumanTF(**{**paper.EQ11, "K": 0.9 * paper.EQ11["K"], "Td": 0.5})
    arx2 = tf.discretise(paper.T)
    second = HVModel("plant2", arx2.c, arx2.b, str(d), str(d / "grid.npz"))
    gap = []
    for m, (k_g, g0, h) in ((pm, (0.2, 5.0, 1.2)), (second, (0.1, 10.0, 1.8))):
        base_tf = HumanTF(**paper.EQ11) if m is pm else tf
        sp = HumanModel(base_tf, Spacing(k_g, g0, h)).discretise(paper.T)
        gap.append(dataclasses.replace(m, name=m.name + "_gap", s=sp.s, g0=sp.g0, h=sp.h))
    return (pm, second), tuple(gap)


@pytest.mark.parametrize("humans", ["velocity", "gap"])
@pytest.mark.parametrize("controller", ["nominal", "gp"])
def test_a_batch_of_two_drivers_gives_each_drivers_rollouts_alone(models, two_drivers, humans, controller):
    # a k-fold's drivers share tasks (Task.mixed): each rollout must be what a batch of its own driver alone gives
    cm = models[0]
    a, b = two_drivers[0] if humans == "velocity" else two_drivers[1]
    owner = [a, b, b, a, b, a, a]
    base = dict(scenario="braking", plant="lodo", controller=controller, settings=Settings(), controller_model=cm,
                segments=BRAKING, duration=3.0, spacing=20.0, exclude_start=1.0, correlation=0.9, include_noise=True,
                seed=0)
    mixed = distribute.Task(**base, plant_model=a, indices=tuple(range(len(owner))), fold="A",
                            mixed=tuple(("A" if m is a else "B", m) for m in owner))
    alone = [distribute.Task(**base, plant_model=m, indices=tuple(i for i, o in enumerate(owner) if o is m), fold=f)
             for m, f in ((a, "A"), (b, "B"))]
    together, apart = gather([mixed], workers=1), gather(alone, workers=1)
    assert_same(together, apart)
    assert mixed.rollout_folds == ("A", "B", "B", "A", "B", "A", "A")
    # and the drivers matter: driver B's rollouts are not what driver A gives with the same draws
    as_a = gather([distribute.Task(**base, plant_model=a, indices=tuple(range(len(owner))), fold="A")], workers=1)
    assert all(as_a[i][0]["distance_hv"] != together[i][0]["distance_hv"] for i, o in enumerate(owner) if o is b)


@pytest.mark.parametrize("kfold", [True, False])
def test_the_drivers_of_one_controller_share_tasks(tmp_path, monkeypatch, kfold):
    # four drivers; with k-fold, D1+D2 and D3+D4 each face one controller (plant_models' `same_as` copies)
    import json

    from pipeline.common import config
    from pipeline.montecarlo.settings import MonteCarlo

    params = config.load_params(Path(__file__).resolve().parents[1] / "params.yaml")
    params["montecarlo"] = dict(params["montecarlo"], plants={"lodo": {"model": "leave_one_driver_out",
                                                                       "correlation": 0.0}})
    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(tmp_path)
    (tmp_path / "models").mkdir()
    (tmp_path / "models/arx.json").write_text((root / "models/arx.json").read_text())   # the controllers' ARX
    drivers = ["D1", "D2", "D3", "D4"]
    first = {"D1": "D1", "D2": "D1", "D3": "D3", "D4": "D3"} if kfold else {d: d for d in drivers}
    models = {}
    for d in drivers:
        for part in ("plant", "controller"):
            out = tmp_path / "models/plants/lodo" / d / part
            out.mkdir(parents=True)
            (out / "arx.json").write_text(json.dumps({"c": list(ARX.c), "b": list(ARX.b)}))
            (out / "grid.npz").write_bytes(b"")
        if first[d] != d:
            models[f"lodo/{d}/controller"] = {"same_as": f"lodo/{first[d]}/controller"}
    (tmp_path / "models/plants/summary.json").write_text(json.dumps({"drivers": drivers, "models": models}))
    tasks = distribute.make_tasks(MonteCarlo.from_params(params), "braking", "lodo", "nominal", 12, chunk=5)
    driver = {i: drivers[i % 4] for i in range(12)}          # rollout i meets driver i mod 4
    got = [(t.controller_model.name, t.indices, t.rollout_folds) for t in tasks]
    if kfold:
        assert got == [("lodo/D1/controller", (0, 1, 4, 5, 8), ("D1", "D2", "D1", "D2", "D1")),
                       ("lodo/D1/controller", (9,), ("D2",)),
                       ("lodo/D3/controller", (2, 3, 6, 7, 10), ("D3", "D4", "D3", "D4", "D3")),
                       ("lodo/D3/controller", (11,), ("D4",))]
    else:
        assert got == [(f"lodo/{d}/controller", tuple(i for i in range(12) if driver[i] == d), (d,) * 3)
                       for d in drivers]
        assert all(t.mixed is None for t in tasks)
    for t in tasks:   # each rollout's plant is its own driver's
        assert [m.name for m in t.rollout_plants] == [f"lodo/{driver[i]}/plant" for i in t.indices]
