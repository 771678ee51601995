"""A command stopped by ``kill`` (SIGTERM) stops its worker processes (and the MLflow UI its server) and leaves no
staged output behind."""

import os
import signal
import socket
import subprocess
import sys
import textwrap
import time

import pytest
from conftest import REPO

STAGE = '''
import os
import time
from pathlib import Path

from pipeline.common.atomic import Staged
from pipeline.common.pool import map_unordered

OUT = Path(os.environ["STOP_TEST_DIR"])


def spin(n):
    (OUT / f"worker-{os.getpid()}").touch()
    t = time.time()
    while time.time() - t < 120:   # a long task, as a plant GP or a chunk of rollouts
        pass
    return n


def main(params):
    with Staged() as out:
        out.json(OUT / "result.json", {"partial": True})
        for _ in map_unordered(spin, range(4), 2):
            pass
'''

DRIVER = '''
import sys
from pipeline import cli

cli.STAGES["spin"] = "spin_stage"
cli.HELP["spin"] = "a stage of long pool tasks"
sys.exit(cli.main(["-q", "spin"]))
'''


def alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:   # a zombie (ended, not yet reaped by its parent) counts as ended
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def start_stage(tmp_path):
    """The fake stage started as ``python -m pipeline spin`` would be; returns it, its stderr file and its workers' PIDs
    once both workers are inside a task."""
    (tmp_path / "spin_stage.py").write_text(textwrap.dedent(STAGE))
    env = {**os.environ, "STOP_TEST_DIR": str(tmp_path), "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}"}
    log = tmp_path / "stderr.txt"   # a file, not a pipe: workers left running would hold a pipe open
    with open(log, "w") as stderr:
        proc = subprocess.Popen([sys.executable, "-c", DRIVER], cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                                stderr=stderr)
    deadline = time.time() + 120
    while len(list(tmp_path.glob("worker-*"))) < 2:
        assert proc.poll() is None, log.read_text()
        assert time.time() < deadline, "the pool's workers did not start"
        time.sleep(0.2)
    workers = [int(p.name.split("-")[1]) for p in tmp_path.glob("worker-*")]
    assert all(alive(pid) for pid in workers)
    return proc, log, workers


def wait_for_workers(workers, groups=False):
    """Fail when one of the processes is still running 30 s on (and kill it, or with ``groups`` its process group:
    a failing run leaves nothing behind)."""
    try:
        deadline = time.time() + 30
        while any(alive(pid) for pid in workers) and time.time() < deadline:
            time.sleep(0.2)
        assert not any(alive(pid) for pid in workers), "a child process kept running after the command stopped"
    finally:
        for pid in workers:
            if alive(pid):
                (os.killpg if groups else os.kill)(pid, signal.SIGKILL)


def test_sigterm_stops_the_pool_workers_and_discards_staged_outputs(tmp_path):
    proc, log, workers = start_stage(tmp_path)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    wait_for_workers(workers)
    err = log.read_text()
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "terminated", err
    assert "Traceback" not in err
    assert not (tmp_path / "result.json").exists()   # the staged output was discarded, not committed


def test_a_killed_worker_is_one_line_naming_the_task_and_memory(tmp_path):
    proc, log, workers = start_stage(tmp_path)
    os.kill(workers[0], signal.SIGKILL)   # as the kernel's out-of-memory killer would
    proc.wait(timeout=60)
    wait_for_workers(workers)
    err = log.read_text()
    assert proc.returncode == 1, err
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith("error: a worker process of spin_stage.spin was killed (exit codes {"), err
    assert "SIGKILL" in line and "resources.memory_gb" in line, line
    assert not (tmp_path / "result.json").exists()


def children(pid):
    """The PIDs whose parent is ``pid``."""
    found = []
    for stat in os.listdir("/proc"):
        if stat.isdigit():
            try:
                with open(f"/proc/{stat}/stat") as f:
                    if int(f.read().split(")")[-1].split()[1]) == pid:
                        found.append(int(stat))
            except (FileNotFoundError, ProcessLookupError):
                pass
    return found


@pytest.mark.slow
def test_killing_the_ui_stops_its_mlflow_server(tmp_path):
    from mlflow.tracking import MlflowClient

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    MlflowClient(tracking_uri=uri).create_experiment("a-store")
    with socket.socket() as s:   # a free port
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    log = tmp_path / "ui.txt"
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "pipeline", "ui", "--port", str(port)], cwd=REPO,
                                env={**os.environ, "MLFLOW_TRACKING_URI": uri}, stdout=out, stderr=subprocess.STDOUT)
    deadline = time.time() + 120
    while not children(proc.pid):   # the server, started in its own process group (stopped as it starts: no wait
        assert proc.poll() is None and time.time() < deadline, log.read_text()   # for it to serve pages)
        time.sleep(0.2)
    time.sleep(1.0)
    servers = children(proc.pid)
    assert servers and all(alive(pid) for pid in servers)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    wait_for_workers(servers, groups=True)   # each server leads its own group
    assert proc.returncode == 143, log.read_text()
    assert log.read_text().strip().splitlines()[-1] == "terminated"
