"""The paper's data: layout, the known anomaly, and the published ARX RMSE (Sec. 2.4)."""

import numpy as np
import pytest

from pipeline import paper
from pipeline.data.readers import read_mat
from pipeline.data.tidy import load_runs
from pipeline.hv.tf import HumanTF
from pipeline.common.scoring import rmse

from helpers import G1_QUALITY as QUALITY, G1_TEST as TEST, G1_TRAIN as TRAIN

pytestmark = pytest.mark.g1


@pytest.fixture(scope="module")
def ingested(g1):
    return load_runs([{"path": str(g1)}], dt=0.1, max_gap=1.0, quality_params=QUALITY, train=TRAIN, test=TEST)


def test_nine_runs_with_documented_shapes(g1):
    runs = read_mat(g1)
    assert sorted(r.run_id for r in runs) == sorted(TRAIN + TEST)  # the stray `ans` is ignored
    for r in runs:
        assert r.frame.shape == ((1796 if r.run_id == "logdata2_ZH" else 1795), 11)
        assert 179 < r.frame.time.iloc[-1] < 180


def test_split_and_grid(ingested):
    table, _, unnamed = ingested
    assert unnamed == []
    assert sorted(table[table.split == "test"].run_id.unique()) == sorted(TEST)
    for _, g in table.groupby("run_id"):
        np.testing.assert_allclose(np.diff(g.time), 0.1, atol=1e-9)


def test_anomaly_is_flagged(ingested):
    _, flags, _ = ingested
    hits = [f for f in flags if f["run"] == "logdata3_RZ" and f["column"] == "v_follower"
            and f["kind"] == "velocity_jump" and abs(f["time"] - 93.4) < 0.15]
    assert hits, "the HV velocity drop of logdata3_RZ near t = 93.4 s is not flagged"
    assert any(f["run"] == "logdata3_RZ" and f["kind"] == "accel_high" and f["value"] == pytest.approx(-366.84)
               for f in flags)


def test_paper_arx_open_loop_rmse_on_test_runs(ingested):
    table, _, _ = ingested
    arx = HumanTF(**paper.EQ11).discretise(paper.T)
    scores = [rmse(arx.simulate(g.v_leader.to_numpy()), g.v_follower.to_numpy())
              for _, g in table[table.split == "test"].groupby("run_id")]
    assert len(scores) == 3
    assert 1.80 <= np.mean(scores) <= 1.95  # paper: 1.88
