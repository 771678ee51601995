"""Markdown pieces of the report: metrics files whose missing keys are errors, numbers, tables, figures."""

import json
import subprocess
from pathlib import Path

from pipeline.common.atomic import file_digest
from pipeline.common.errors import PipelineError


class Metrics:
    """A metrics file whose missing keys are errors naming the file and the key."""

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.exists():
            raise PipelineError(f"{self.path}: missing; the report needs it (run `dvc repro`)")
        self.data = json.loads(self.path.read_text())

    def get(self, *keys):
        node = self.data
        for i, k in enumerate(keys):
            if not isinstance(node, dict) or k not in node:
                raise PipelineError(f"{self.path}: missing key {'.'.join(map(str, keys[: i + 1]))}; the report needs it")
            node = node[k]
        return node


def revision():
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "unknown", ""
    lock = file_digest("dvc.lock", "md5")[:12] if Path("dvc.lock").exists() else "none"
    return f"git {commit}{' (with uncommitted changes)' if dirty else ''}, dvc.lock md5 {lock}"


def fmt(x, nd=2):
    return "n/a" if x is None else f"{x:.{nd}f}"


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def figure(path, caption):
    rel = Path(path).relative_to("reports") if str(path).startswith("reports") else Path(path)
    if not Path(path).exists():
        raise PipelineError(f"{path}: figure missing; the report needs it")
    return f"![{caption}]({rel.as_posix()})"


def cells(v, nd=2):
    return " / ".join(fmt(x, nd) for x in v) if v else "n/a"


def ci(m, nd=2, pct=False):
    """``value [low, high]`` of a metric with an interval."""
    k = 100.0 if pct else 1.0
    unit = " %" if pct else ""
    return f"{fmt(k * m['value'], nd)} [{fmt(k * m['ci_low'], nd)}, {fmt(k * m['ci_high'], nd)}]{unit}"
