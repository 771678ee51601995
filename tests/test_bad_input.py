"""Bad input: one-line error naming file and run, non-zero exit, no traceback, outputs intact.

The CLI runs in this process (``pipeline.cli.main``, what ``python -m pipeline`` calls), so the
33 cases cost no interpreter start each; a few cases also run as a real ``python -m pipeline``
process, where the exit code and the absence of a traceback are the operating system's.
"""

import os
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import yaml
from helpers import REPO, g1_like_log, run_cli, write_mat

GOOD = "good.mat"


#: (command, case) pairs also run as a real process
SUBPROCESS = {("validate", "empty"), ("validate", "wrong_columns"), ("ingest", "non_numeric")}


def run_process(cwd, *args):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "pipeline", "--quiet", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def make_csv(path, frame):
    frame.to_csv(path, index=False)
    return path


def csv_frame(n=100):
    t = np.arange(n) * 0.1
    return pd.DataFrame({"time": t, "v_leader": 10 + np.sin(t), "v_follower": 9 + np.sin(t - 0.5)})


def bad_cases(tmp):
    """name -> (list of source specs, expected text in the message, run named or None)."""
    log = g1_like_log()
    cases = {}
    (tmp / "empty.mat").write_bytes(b"")
    cases["empty"] = ([{"path": "empty.mat"}], "empty file", None)
    (tmp / "junk.mat").write_bytes(b"this is not a MAT file at all\n" * 20)
    cases["not_mat"] = ([{"path": "junk.mat"}], "not a readable MAT file", None)
    write_mat(tmp / "full.mat", {"logdata1_AA": log})
    data = (tmp / "full.mat").read_bytes()
    (tmp / "trunc.mat").write_bytes(data[: len(data) // 2])
    cases["truncated"] = ([{"path": "trunc.mat"}], "not a readable MAT file", None)
    write_mat(tmp / "noruns.mat", {"ans": np.arange(5.0), "speed": log})
    cases["no_runs"] = ([{"path": "noruns.mat"}], "no run variables", None)
    write_mat(tmp / "cols.mat", {"logdata1_AA": log[:, :9]})
    cases["wrong_columns"] = ([{"path": "cols.mat"}], "expected N x 11", "logdata1_AA")
    make_csv(tmp / "nofollow.csv", csv_frame().drop(columns="v_follower"))
    cases["missing_follower"] = ([{"path": "nofollow.csv"}], "missing column 'v_follower'", "nofollow")
    f = csv_frame().astype(object)
    f.loc[7, "v_leader"] = "fast"
    make_csv(tmp / "text.csv", f)
    cases["non_numeric"] = ([{"path": "text.csv"}], "non-numeric value 'fast'", "text")
    f = csv_frame()
    f.loc[20, "time"] = f.loc[18, "time"]
    make_csv(tmp / "backwards.csv", f)
    cases["time_not_increasing"] = ([{"path": "backwards.csv"}], "time not increasing", "backwards")
    f = csv_frame()
    f.loc[50:, "time"] += 1.5
    make_csv(tmp / "gap.csv", f)
    cases["time_gap"] = ([{"path": "gap.csv"}], "exceeds max_gap", "gap")
    bad = log.copy()
    bad[30, 7] = np.nan
    write_mat(tmp / "nan.mat", {"logdata1_AA": bad})
    cases["nan_velocity"] = ([{"path": "nan.mat"}], "non-finite v_follower", "logdata1_AA")
    write_mat(tmp / "dup.mat", {"logdata1_BB": log})
    cases["duplicate_run"] = ([{"path": GOOD}, {"path": "dup.mat"}], "run id also defined in good.mat", "logdata1_BB")
    return cases


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bad")
    write_mat(tmp / GOOD, {"logdata1_BB": g1_like_log(seed=1), "logdata2_BB": g1_like_log(seed=2)})
    return tmp, bad_cases(tmp)


def write_params(tmp, sources):
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["data"] = {"dataset": "t", "datasets": {"t": {"sources": sources, "train": [], "test": []}}}
    (tmp / "params.yaml").write_text(yaml.safe_dump(params))


CASES = ["empty", "not_mat", "truncated", "no_runs", "wrong_columns", "missing_follower", "non_numeric",
         "time_not_increasing", "time_gap", "nan_velocity", "duplicate_run"]


def assert_one_line_error(proc, path, text, run):
    out = (proc.stdout + proc.stderr).strip()
    assert proc.returncode != 0, out
    assert "Traceback" not in out, out
    lines = [ln for ln in out.splitlines() if path in ln]
    assert len(lines) == 1, out
    assert text in lines[0], out
    if run:
        assert f"{path}: {run}:" in lines[0], out


@pytest.mark.parametrize("case", CASES)
def test_validate_rejects(workdir, case):
    tmp, cases = workdir
    sources, text, run = cases[case]
    proc = run_cli(tmp, "validate", *[s["path"] for s in sources])
    assert_one_line_error(proc, sources[-1]["path"], text, run)
    if ("validate", case) in SUBPROCESS:
        assert_one_line_error(run_process(tmp, "validate", *[s["path"] for s in sources]), sources[-1]["path"], text, run)


@pytest.mark.parametrize("case", CASES)
def test_ingest_rejects_and_keeps_outputs(workdir, case):
    tmp, cases = workdir
    work = tmp / f"ingest_{case}"
    work.mkdir()
    for f in tmp.iterdir():
        if f.is_file():
            shutil.copy(f, work / f.name)
    write_params(work, [{"path": GOOD}])
    ok = run_cli(work, "ingest")
    assert ok.returncode == 0, ok.stderr
    before = {p: p.read_bytes() for p in [work / "data_processed/runs.parquet", work / "reports/data_quality.json"]}
    sources, text, run = cases[case]
    write_params(work, sources)
    proc = run_process(work, "ingest") if ("ingest", case) in SUBPROCESS else run_cli(work, "ingest")
    assert_one_line_error(proc, sources[-1]["path"], text, run)
    for p, content in before.items():
        assert p.read_bytes() == content, f"{p} changed"
    assert not [p for p in (work / "data_processed").iterdir() if p.name.startswith(".")], "temporary files left"


def test_nan_repaired_and_flagged_under_interpolate(workdir):
    tmp, _ = workdir
    from pipeline.data.tidy import load_runs

    q = {"policy": "interpolate", "speed_min": 0.0, "speed_max": 70.0, "accel_max": 15.0}
    table, flags, _ = load_runs([{"path": str(tmp / "nan.mat")}], dt=0.1, max_gap=1.0, quality_params=q)
    assert np.isfinite(table.v_follower).all()
    assert any(f["kind"] == "nonfinite" and f["column"] == "v_follower" and f["time"] == pytest.approx(3.0) for f in flags)
    log = g1_like_log()
    assert table.v_follower[30] == pytest.approx(0.5 * (log[29, 7] + log[31, 7]))


def test_valid_file_passes_validate(workdir):
    tmp, _ = workdir
    proc = run_cli(tmp, "validate", GOOD)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert [ln.split(": ")[1] for ln in proc.stdout.splitlines()] == ["logdata1_BB", "logdata2_BB"]


def test_the_quality_report_counts_frame_gaps_and_standing_periods(tmp_path):
    """A log with two dropped frames and a 3 s stop: the clock and standing figures count exactly those."""
    from helpers import write_mat

    from pipeline.data.quality import standing
    from pipeline.data.tidy import load_runs

    log = g1_like_log(n=300)
    log[100:130, 7] = 0.0                              # the follower stands for 3 s (30 samples at 0.1 s)
    log = np.delete(log, [50, 200], axis=0)            # two dropped frames: steps of 0.2 s
    path = write_mat(tmp_path / "gaps.mat", {"logdata1_QQ": log})
    q = {"policy": "keep", "speed_min": 0.0, "speed_max": 70.0, "accel_max": 15.0}
    table, _, _, clocks = load_runs([{"path": str(path)}], dt=0.1, max_gap=1.0, quality_params=q, with_clocks=True)
    c = clocks["logdata1_QQ"]
    assert c["frame_gaps"] == 2 and c["step_max"] == pytest.approx(0.2) and c["step_median"] == pytest.approx(0.1)
    run = table[table.run_id == "logdata1_QQ"]
    # the stop's samples lie on the 0.1 s grid (the dropped frames are elsewhere): 30 samples, 3 s
    assert standing(run.time.to_numpy(), run.v_follower.to_numpy()) == {"periods": 1, "seconds": 3.0}
