"""Tidy-table ingest: units, column mapping, resampling, split, quality policy."""

import numpy as np
import pandas as pd
import pytest
from helpers import g1_like_log, write_mat

from pipeline.data.tidy import assign_split, load_runs
from pipeline.common.errors import PipelineError

Q = {"policy": "keep", "speed_min": 0.0, "speed_max": 70.0, "accel_max": 15.0}


def test_csv_in_ft_per_s_with_other_names_is_converted(tmp_path):
    t = np.arange(0, 20, 0.1)
    v_ms = 10 + 2 * np.sin(t / 2)
    pd.DataFrame({"clock": t, "lead_fps": v_ms / 0.3048, "me_fps": (v_ms - 1) / 0.3048}).to_csv(tmp_path / "drv.csv", index=False)
    spec = {"path": str(tmp_path / "drv.csv"), "driver": "XY", "scenario": 4, "units": "ft/s",
            "columns": {"time": "clock", "v_leader": "lead_fps", "v_follower": "me_fps"}}
    table, _, _ = load_runs([spec], dt=0.1, max_gap=1.0, quality_params=Q)
    np.testing.assert_allclose(table.v_leader, v_ms, atol=1e-9)
    assert set(table.driver) == {"XY"} and set(table.scenario) == {"4"} and set(table.run_id) == {"drv"}


def test_30hz_log_is_resampled_onto_the_grid(tmp_path):
    t = np.arange(0, 30, 1 / 30)
    # piecewise-linear signals are reproduced exactly by linear interpolation at the knots' resolution
    lead = np.interp(t, [0, 10, 20, 30], [0, 12, 12, 6])
    pd.DataFrame({"time": t, "v_leader": lead, "v_follower": 0.9 * lead}).to_csv(tmp_path / "fast.csv", index=False)
    table, _, _ = load_runs([{"path": str(tmp_path / "fast.csv")}], dt=0.1, max_gap=1.0, quality_params=Q)
    grid = np.arange(len(table)) * 0.1
    np.testing.assert_allclose(table.time, grid, atol=1e-12)
    np.testing.assert_allclose(table.v_leader, np.interp(grid, [0, 10, 20, 30], [0, 12, 12, 6]), atol=1e-9)
    assert grid[-1] == pytest.approx(np.floor(t[-1] * 10) / 10)


def test_mask_policy_marks_jump_invalid(tmp_path):
    log = g1_like_log()
    log[100:, 7] -= 8.0  # a sudden drop that persists: |dv/dt| = 80 m/s^2 at t = 10 s
    write_mat(tmp_path / "j.mat", {"logdata1_AA": log})
    for policy, n_invalid in (("keep", 0), ("interpolate", 0), ("mask", 1)):
        table, flags, _ = load_runs([{"path": str(tmp_path / "j.mat")}], dt=0.1, max_gap=1.0, quality_params={**Q, "policy": policy})
        assert any(f["kind"] == "velocity_jump" and f["time"] == pytest.approx(10.0) for f in flags)
        assert (~table.valid).sum() == n_invalid
        if policy == "keep":
            assert table.v_follower[100] == pytest.approx(log[100, 7])
        else:
            assert table.v_follower[100] == pytest.approx(0.5 * (log[99, 7] + log[101, 7]))


def test_split_unnamed_runs_go_to_train_and_missing_names_fail():
    split, unnamed = assign_split(["a", "b", "c"], train=["a"], test=["b"])
    assert split == {"a": "train", "b": "test", "c": "train"} and unnamed == ["c"]
    with pytest.raises(PipelineError, match="configured test run"):
        assign_split(["a", "b"], train=["a"], test=["z"])
