"""add-dataset: a new driver log goes through validation, data_raw/ and the pipeline."""

import json

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers import BIN, cli, sh

def ft_csv(path):
    t = np.arange(0, 120, 0.1)
    lead = np.interp(t, [0, 8, 50, 58, 120], [0, 15, 15, 8, 8])
    own = np.interp(t - 1.0, t, lead, left=0.0) * 0.98
    pd.DataFrame({"clock": t, "front_fps": lead / 0.3048, "me_fps": own / 0.3048}).to_csv(path, index=False)
    return path


@pytest.mark.slow
def test_csv_in_ft_per_s_reaches_identification(repo, tmp_path):
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["identify"].update(n_starts=1, max_nfev=30)   # that bob's run is identified, not how well the TF fits
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    src = ft_csv(tmp_path / "bob_run.csv")
    proc = cli(repo, "add-dataset", str(src), "--driver", "bob", "--scenario", "9", "--units", "ft/s",
               "--columns", "time=clock,v_leader=front_fps,v_follower=me_fps")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "ingest" in proc.stdout  # what dvc repro will rerun
    assert (repo / "data_raw/bob_run.csv").read_bytes() == src.read_bytes()  # copied unchanged
    manifest = yaml.safe_load((repo / "data_raw/manifest.yaml").read_text())
    assert manifest["datasets"]["default"][0]["driver"] == "bob"
    sh(repo, str(BIN / "dvc"), "repro", "-q", "evaluate_arx")
    dq = json.loads((repo / "reports/data_quality.json").read_text())
    assert dq["runs"]["bob_run"]["driver"] == "bob" and dq["runs"]["bob_run"]["split"] == "train"
    ident = json.loads((repo / "reports/metrics/identify.json").read_text())
    assert "bob_run" in ident["per_run"] and "bob_run" in ident["runs_not_named_in_split"]
    runs = pd.read_parquet(repo / "data_processed/runs.parquet")
    bob = runs[runs.run_id == "bob_run"]
    assert bob.v_leader.max() == pytest.approx(15.0, abs=1e-6)  # ft/s converted to m/s


@pytest.mark.slow
def test_30hz_example_is_resampled(repo):
    proc = cli(repo, "add-dataset", "examples/driver_30hz.csv", "--driver", "SD", "--scenario", "2", "--split", "test",
               "--units", "km/h", "--columns", "time=t_s,v_leader=lead_kmh,v_follower=own_kmh")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert cli(repo, "ingest").returncode == 0
    runs = pd.read_parquet(repo / "data_processed/runs.parquet")
    sd = runs[runs.run_id == "driver_30hz"]
    assert sd.split.iloc[0] == "test" and sd.driver.iloc[0] == "SD"
    np.testing.assert_allclose(np.diff(sd.time), 0.1, atol=1e-9)
    assert len(sd) == pytest.approx(1800, abs=2)
    raw = pd.read_csv(repo / "examples/driver_30hz.csv")
    np.testing.assert_allclose(sd.v_leader.to_numpy()[::50], np.interp(sd.time.to_numpy()[::50], raw.t_s, raw.lead_kmh) / 3.6,
                               atol=1e-9)


def test_bad_file_is_refused_with_nothing_written(repo, tmp_path):
    bad = tmp_path / "bad.csv"
    pd.DataFrame({"time": np.arange(50) * 0.1, "v_leader": np.ones(50)}).to_csv(bad, index=False)
    proc = cli(repo, "add-dataset", str(bad), "--driver", "x")
    assert proc.returncode == 1
    assert "missing column 'v_follower'" in proc.stderr and "Traceback" not in proc.stderr
    assert not (repo / "data_raw/bad.csv").exists() and not (repo / "data_raw/manifest.yaml").exists()
