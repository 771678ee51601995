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
from helpers import REPO

STAGE = '''
import os
import signal
import time
from pathlib import Path

from pipeline.common.atomic import Staged
from pipeline.common.errors import PipelineError
from pipeline.common.pool import map_unordered

OUT = Path(os.environ["STOP_TEST_DIR"])


MODE = os.environ.get("STOP_TEST_MODE", "spin")


def spin(n):
    (OUT / f"worker-{os.getpid()}").touch()
    if MODE == "crash":   # as a fault in compiled code would end it
        os.kill(os.getpid(), signal.SIGSEGV)
    if MODE == "fail" and n == 0:   # one quick task: the stage fails on its result while the others run
        return n
    t = time.time()
    while time.time() - t < 120:   # a long task, as a plant GP or a chunk of rollouts
        pass
    return n


def main(params):
    try:
        with Staged() as out:
            out.json(OUT / "result.json", {"partial": True})
            for n, _ in map_unordered(spin, range(4), 2):
                if MODE == "fail":
                    raise PipelineError(f"result {n} is not what the stage expected")
    finally:   # a clean-up of the stage's own that takes a while
        if MODE == "slow_cleanup":
            time.sleep(1.0)
            (OUT / "cleaned").touch()
'''

DRIVER = '''
import sys
from pipeline import cli

cli.STAGES["spin"] = "spin_stage"
cli.HELP["spin"] = "a stage of long pool tasks"
sys.exit(cli.main(["-q", "spin"]))
'''


def proc_stat(pid):
    """``(state, parent PID, process group)`` of process ``pid`` from /proc, or ``None`` once it has gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            state, parent, group = f.read().split(")")[-1].split()[:3]
    except (FileNotFoundError, ProcessLookupError):
        return None
    return state, int(parent), int(group)


def processes():
    """``(pid, proc_stat(pid))`` of every process still there."""
    for name in os.listdir("/proc"):
        if name.isdigit() and (stat := proc_stat(int(name))) is not None:
            yield int(name), stat


def alive(pid):
    stat = proc_stat(pid)
    return stat is not None and stat[0] != "Z"   # a zombie (ended, not yet reaped by its parent) counts as ended


def start_stage(tmp_path, mode="spin"):
    """The fake stage started as ``python -m pipeline spin`` would be; returns it, its stderr file and its workers' PIDs
    once both workers are inside a task."""
    (tmp_path / "spin_stage.py").write_text(textwrap.dedent(STAGE))
    env = {**os.environ, "STOP_TEST_DIR": str(tmp_path), "STOP_TEST_MODE": mode,
           "PYTHONPATH": f"{tmp_path}{os.pathsep}{REPO}"}
    log = tmp_path / "stderr.txt"   # a file, not a pipe: workers left running would hold a pipe open
    with open(log, "w") as stderr:
        proc = subprocess.Popen([sys.executable, "-c", DRIVER], cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                                stderr=stderr)
    if mode in ("crash", "fail"):   # its workers end (crash) or are stopped by the stage (fail) by themselves
        return proc, log, []
    deadline = time.time() + 120
    while len(list(tmp_path.glob("worker-*"))) < 2:
        assert proc.poll() is None, log.read_text()
        assert time.time() < deadline, "the pool's workers did not start"
        time.sleep(0.2)
    workers = [int(p.name.split("-")[1]) for p in tmp_path.glob("worker-*")]
    assert all(alive(pid) for pid in workers)
    return proc, log, workers


def ended(proc, workers, tmp_path, timeout=60):
    """Wait for the command to end, then for its workers (every worker that started a task); kill whatever is left
    when either does not end in time.  Returns the command's stderr."""
    try:
        proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
        wait_for_workers(workers or [int(p.name.split("-")[1]) for p in tmp_path.glob("worker-*")])
    return (tmp_path / "stderr.txt").read_text()


def nothing_published(tmp_path):
    """Neither the staged output nor its temporary file is left."""
    return not (tmp_path / "result.json").exists() and not list(tmp_path.glob(".result.json.*.tmp"))


def wait_for_workers(workers):
    """Fail when one of the processes is still running 30 s on (and kill it: a failing run leaves nothing behind)."""
    try:
        deadline = time.time() + 30
        while any(alive(pid) for pid in workers) and time.time() < deadline:
            time.sleep(0.2)
        assert not any(alive(pid) for pid in workers), "a child process kept running after the command stopped"
    finally:
        for pid in workers:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_sigterm_stops_the_pool_workers_and_discards_staged_outputs(tmp_path):
    proc, log, workers = start_stage(tmp_path)
    proc.send_signal(signal.SIGTERM)
    err = ended(proc, workers, tmp_path)
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == ["terminated"], err
    assert nothing_published(tmp_path)   # the staged output was discarded, not committed


def test_a_second_kill_while_the_first_unwinds_is_ignored(tmp_path):
    proc, log, workers = start_stage(tmp_path, mode="slow_cleanup")
    for _ in range(2):   # as an impatient user or a supervisor would, while the stage cleans up for 1 s
        proc.send_signal(signal.SIGTERM)
        time.sleep(0.25)
    err = ended(proc, workers, tmp_path)
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == ["terminated"], err
    assert (tmp_path / "cleaned").exists(), "the clean-up was cut short"
    assert nothing_published(tmp_path)


def test_a_third_kill_ends_the_command_at_once(tmp_path):
    proc, log, workers = start_stage(tmp_path, mode="slow_cleanup")
    for _ in range(3):
        proc.send_signal(signal.SIGTERM)
        time.sleep(0.1)
    ended(proc, workers, tmp_path)
    assert proc.returncode == -signal.SIGTERM   # ended by the signal itself, inside the 1 s clean-up
    assert not (tmp_path / "cleaned").exists()


def test_a_killed_worker_is_one_line_naming_the_task_and_memory(tmp_path):
    proc, log, workers = start_stage(tmp_path)
    os.kill(workers[0], signal.SIGKILL)   # as the kernel's out-of-memory killer would
    err = ended(proc, workers, tmp_path)
    assert proc.returncode == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: a worker process of spin_stage.spin was killed (exit codes {"), err
    assert "SIGKILL" in lines[0] and "resources.memory_gb" in lines[0], lines[0]
    assert nothing_published(tmp_path)


def test_a_crashed_worker_is_one_line_saying_it_crashed_not_memory(tmp_path):
    proc, log, _ = start_stage(tmp_path, mode="crash")
    err = ended(proc, [], tmp_path)
    assert proc.returncode == 1, err
    lines = err.strip().splitlines()   # after the worker's own fault report (loky's faulthandler), one line
    assert lines[-1].startswith("error: a worker process of spin_stage.spin crashed (exit codes {"), err
    assert "SIGSEGV" in lines[-1] and "memory" not in lines[-1], lines[-1]
    assert "Traceback" not in err and sum(line.startswith("error:") for line in lines) == 1, err
    assert nothing_published(tmp_path)


def test_a_stage_that_fails_on_a_result_while_tasks_run_says_one_line(tmp_path):
    # the pool is given up with tasks still running: they are cancelled without joblib's multi-line warning
    proc, log, _ = start_stage(tmp_path, mode="fail")
    err = ended(proc, [], tmp_path)
    assert proc.returncode == 1, err
    assert err.strip().splitlines() == ["error: result 0 is not what the stage expected"], err
    assert nothing_published(tmp_path)


def children(pid):
    """The PIDs whose parent is ``pid``."""
    return [child for child, (_, parent, _) in processes() if parent == pid]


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
    # `mlflow ui` (the UI's child, leading a process group of its own) starts the uvicorn server and a job runner:
    # the kill comes once one of them runs, so that stopping only the child would leave them behind
    deadline = time.time() + 120
    group = None
    try:
        while group is None:
            assert proc.poll() is None and time.time() < deadline, log.read_text()
            group = next((pid for pid in children(proc.pid) if children(pid)), None)
            time.sleep(0.2)
        assert os.getpgid(group) == group   # the server leads its own group, and its children are in it
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
        deadline = time.time() + 30
        while group_alive(group) and time.time() < deadline:
            time.sleep(0.2)
        assert not group_alive(group), "a process of the MLflow server's group outlived `python -m pipeline ui`"
    finally:
        if proc.poll() is None:
            proc.kill()
        if group is not None and group_alive(group):
            os.killpg(group, signal.SIGKILL)
    assert proc.returncode == 143, log.read_text()
    assert "terminated" in log.read_text().splitlines(), log.read_text()   # (the server writes to the same file)
    assert "Traceback" not in log.read_text(), log.read_text()


def group_alive(pgid):
    """Whether a process (not a zombie) of process group ``pgid`` is still running."""
    return any(group == pgid and state != "Z" for _, (state, _, group) in processes())


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_inside_held_stops_is_delivered_when_the_block_ends(signum):
    from pipeline.common.signals import held_stops

    seen = []
    previous = signal.signal(signum, lambda s, frame: seen.append(f"handled {s}"))
    try:
        with held_stops():
            os.kill(os.getpid(), signum)
            time.sleep(0.05)   # time enough for Python to run a handler that was not held off
            seen.append("block done")
        assert seen == ["block done", f"handled {signum}"]
        with held_stops():   # nothing held: nothing delivered
            pass
        assert seen == ["block done", f"handled {signum}"]
        assert signal.getsignal(signum) is not None and signal.getsignal(signum).__name__ == "<lambda>"
    finally:
        signal.signal(signum, previous)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_while_outputs_are_published_publishes_all_of_them(tmp_path, monkeypatch, signum):
    # Ctrl-C or a kill lands between two renames: every output is this run's (not some new and some old), then it
    # stops
    from pipeline import cli
    from pipeline.common import atomic

    for k in range(3):
        (tmp_path / f"{k}.json").write_text("old")
    rename = os.replace
    done = []

    def replace(src, dst):
        if not done:
            os.kill(os.getpid(), signum)
            time.sleep(0.05)
        rename(src, dst)
        done.append(dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(cli.Terminated if signum == signal.SIGTERM else KeyboardInterrupt), cli.unwinding():
            with atomic.Staged() as out:
                for k in range(3):
                    out.json(tmp_path / f"{k}.json", {"k": k})
    finally:
        signal.signal(signal.SIGINT, previous)
    assert [(tmp_path / f"{k}.json").read_text() for k in range(3)] == [f'{{\n  "k": {k}\n}}\n' for k in range(3)]
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_kill_while_the_ui_starts_its_server_stops_the_server(tmp_path, monkeypatch):
    # the kill lands after the server's process exists and before the UI holds its PID: it must still be stopped
    from mlflow.tracking import MlflowClient

    from pipeline import cli
    from pipeline.tracking import ui

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    MlflowClient(tracking_uri=uri).create_experiment("a-store")
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    start = subprocess.Popen
    started = []

    def popen(cmd, **kw):   # a stand-in server, in its own group as the real one
        started.append(start([sys.executable, "-c", "import time; time.sleep(120)"], **kw))
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)   # time enough for Python to run a handler that was not held off
        return started[-1]

    monkeypatch.setattr(ui.subprocess, "Popen", popen)
    try:
        with pytest.raises(cli.Terminated), cli.unwinding():
            ui.main("hv-discrepancy", port=1)
    finally:
        monkeypatch.undo()
        server = started[0] if started else None
        alive_after = server is not None and server.poll() is None
        if alive_after:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait()
    assert started and not alive_after, "the server started while the kill arrived outlived the UI"
