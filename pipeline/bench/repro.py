"""``python -m pipeline bench-repro``: the whole ``dvc repro``, stage by stage, with wall time and peak memory.

Every stage of ``dvc.yaml`` is run one at a time (``dvc repro --single-item
--force <stage>``), upstream before downstream (``dvc dag``; ``dvc.yaml`` order among
stages that do not depend on each other): a fresh checkout's whole ``dvc repro``.  For each: its wall time, the peak
resident memory of its process tree (the sum over the stage's process and its
workers, sampled every ``interval`` seconds from ``/proc``) and the peak of its
largest single process (from the kernel, exact).  Printed as a table and written
to ``--output`` (JSON, atomically) with the dataset, the machine and the commit.
A stage that fails stops the run with its name; what was measured so far is written.
"""

import os
import platform
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

from pipeline.common.atomic import write_json
from pipeline.common.errors import PipelineError

PAGE = os.sysconf("SC_PAGE_SIZE")
GIB = 1024.0**3


def _dvc(dvc, *args):
    res = subprocess.run([dvc, *args], capture_output=True, text=True)
    if res.returncode != 0:
        raise PipelineError(f"{dvc} {' '.join(args)} failed: {(res.stderr or res.stdout).strip()}")
    return res.stdout


def stage_order(dvc="dvc"):
    """Every stage, upstream first: ``dvc dag`` edges, ``dvc.yaml`` order among independent stages."""
    names = _dvc(dvc, "stage", "list", "--name-only").split()
    edges = re.findall(r'^"([^"]+)" -> "([^"]+)";', _dvc(dvc, "dag", "--dot"), flags=re.M)
    upstream = {n: set() for n in names}
    for a, b in edges:
        upstream.setdefault(b, set()).add(a)
    order, done = [], set()
    while len(order) < len(names):
        ready = next(n for n in names if n not in done and upstream[n] <= done)
        order.append(ready)
        done.add(ready)
    return order


def _children():
    """``{ppid: [pid, ...]}`` of every process now running."""
    kids = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        kids.setdefault(ppid, []).append(int(entry))
    return kids


def tree_rss_bytes(pid):
    """Resident bytes of ``pid`` and all its descendants now."""
    kids, total, todo = _children(), 0, [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/statm") as f:
                total += int(f.read().split()[1]) * PAGE
        except (OSError, IndexError, ValueError):
            pass
        todo.extend(kids.get(p, []))
    return total


def measure(cmd, interval=0.25):
    """Run ``cmd``; ``(returncode, seconds, peak tree bytes sampled, peak single-process bytes)``."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd)
    peak, stop = [0], threading.Event()

    def sample():
        while not stop.wait(interval):
            peak[0] = max(peak[0], tree_rss_bytes(proc.pid))

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - t0
    stop.set()
    th.join()
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, seconds, peak[0], usage.ru_maxrss * 1024


def _commit():
    res = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return res.stdout.strip() or None


def main(params, output, dvc="dvc", interval=0.25, stages=None):
    """Measure every stage (or those named in ``stages``, in dvc order); returns the record written to ``output``."""
    from pipeline.common import config

    names = stage_order(dvc)
    if stages:
        unknown = sorted(set(stages) - set(names))
        if unknown:
            raise PipelineError(f"bench-repro: no stage {', '.join(unknown)} in dvc.yaml")
        names = [n for n in names if n in set(stages)]
    record = {"dataset": config.dataset(params)["name"], "commit": _commit(), "machine": {
        "cpus": os.cpu_count(), "python": platform.python_version(), "node": platform.node()},
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "stages": []}
    print(f"bench-repro: {len(names)} stages on {record['dataset']!r}", file=sys.stderr)
    failed = None
    for name in names:
        rc, seconds, tree, single = measure([dvc, "repro", "--single-item", "--force", name], interval)
        record["stages"].append({"stage": name, "seconds": round(seconds, 1), "peak_tree_gib": round(tree / GIB, 3),
                                 "peak_process_gib": round(single / GIB, 3), "returncode": rc})
        print(f"bench-repro: {name}: {seconds:.1f} s, peak {tree / GIB:.2f} GiB (largest process "
              f"{single / GIB:.2f} GiB)", file=sys.stderr)
        if rc != 0:
            failed = name
            break
    st = record["stages"]
    record["total_seconds"] = round(sum(s["seconds"] for s in st), 1)
    record["peak_tree_gib"] = max(s["peak_tree_gib"] for s in st)
    write_json(Path(output), record)
    print(table(record))
    if failed:
        raise PipelineError(f"bench-repro: stage {failed} failed (exit {st[-1]['returncode']}); "
                            f"the stages before it are in {output}")
    return record


def table(record):
    """The record as a Markdown table (stage, wall time, peak memory)."""
    lines = [f"`dvc repro` on {record['dataset']!r} (commit {record['commit']}, {record['machine']['cpus']} CPUs)", "",
             "| stage | wall time | peak memory, process tree (GiB) | largest process (GiB) |", "|---|---|---|---|"]
    for s in record["stages"]:
        lines.append(f"| {s['stage']} | {duration(s['seconds'])} | {s['peak_tree_gib']:.2f} | {s['peak_process_gib']:.2f} |")
    lines.append(f"| **total** | **{duration(record['total_seconds'])}** | **{record['peak_tree_gib']:.2f}** (max) | |")
    return "\n".join(lines)


def duration(seconds):
    """``"33 min 54 s"`` (whole seconds from a minute on), ``"59.4 s"`` below."""
    if float(seconds) < 60.0:
        return f"{float(seconds):.1f} s"
    m, s = divmod(round(float(seconds)), 60)
    return f"{m} min {s} s"
