"""bench-repro against what its stages are known to do: their order, their sleep and their allocation."""

import json
import subprocess
import sys

import pytest

from pipeline.bench import repro as benchrepro
from pipeline.common.errors import PipelineError

DVC_YAML = """stages:
  broken:
    cmd: {py} -c "raise SystemExit(3)"
    deps: [b.txt]
  first:
    cmd: {py} -c "import time; b = bytearray(300 * 2**20); b[::4096] = b'x' * len(b[::4096]); time.sleep(1.5); open('a.txt', 'w').write('a')"
    outs: [a.txt]
  second:
    cmd: {py} -c "import subprocess, sys; subprocess.run([sys.executable, '-c', 'import time; b = bytearray(200 * 2**20); b[::4096] = b\\"y\\" * len(b[::4096]); time.sleep(1.0)'], check=True); open('b.txt', 'w').write(open('a.txt').read())"
    deps: [a.txt]
    outs: [b.txt]
"""


@pytest.fixture
def repo(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    subprocess.run(["git", "init", "-q"], check=True)
    subprocess.run(["dvc", "init", "-q"], check=True)
    (tmp_path / "dvc.yaml").write_text(DVC_YAML.format(py=sys.executable))
    return tmp_path


@pytest.mark.slow
def test_stages_are_timed_and_their_memory_measured_in_dvc_order(repo):
    params = {"data": {"dataset": "toy", "datasets": {"toy": {"sources": []}}}}
    with pytest.raises(PipelineError, match="stage broken failed"):
        benchrepro.main(params, repo / "out.json", dvc="dvc", interval=0.05)
    record = json.loads((repo / "out.json").read_text())
    assert [s["stage"] for s in record["stages"]] == ["first", "second", "broken"]
    first, second, broken = record["stages"]
    assert first["seconds"] >= 1.5 and second["seconds"] >= 1.0
    # 300 MiB touched in the stage's own process; 200 MiB in a grandchild: the tree sum sees both,
    # the largest single process is the 300 MiB one in the first stage
    assert 0.29 <= first["peak_tree_gib"] and 0.29 <= first["peak_process_gib"] < 0.6
    assert 0.19 <= second["peak_tree_gib"] < 0.5
    assert broken["returncode"] != 0
    assert record["total_seconds"] == pytest.approx(sum(s["seconds"] for s in record["stages"]), abs=0.2)
    assert (repo / "b.txt").read_text() == "a"
    assert "| first |" in benchrepro.table(record)
    assert benchrepro.stage_order() == ["first", "second", "broken"]
    only = benchrepro.main(params, repo / "second.json", interval=0.05, stages=["second"])
    assert [s["stage"] for s in only["stages"]] == ["second"] and only["stages"][0]["returncode"] == 0
    with pytest.raises(PipelineError, match="no stage third"):
        benchrepro.main(params, repo / "x.json", stages=["third"])


@pytest.mark.parametrize("seconds, text", [(119.6, "2 min 0 s"), (2034.3, "33 min 54 s"), (59.4, "59.4 s"),
                                           (60.0, "1 min 0 s"), (3612.4, "60 min 12 s")])
def test_durations_round_to_whole_seconds_before_splitting_minutes(seconds, text):
    # 119.6 s was printed "1 min 60 s": the seconds were rounded after the split
    assert benchrepro.duration(seconds) == text
