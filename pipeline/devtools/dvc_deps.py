"""``python -m pipeline dvc-deps``: write every stage's code dependencies in dvc.yaml from its import closure.

A stage runs ``python -m pipeline <command>``: ``pipeline/__main__.py``, the CLI,
the command's module (``pipeline.stages.<command>``) and every module of ``pipeline/``
they import, at module level or inside functions.  The closure is found by the
standard library's :mod:`modulefinder` restricted to this repository (third-party
packages are not followed).  Each stage's ``deps`` become its data dependencies as
written by hand, then the closure's files, sorted; the stage's keys are ordered
``cmd, params, outs, metrics, plots, deps`` so that what a stage does reads first.
Nothing else in dvc.yaml changes.  ``--check`` writes nothing and fails when
a dvc.yaml differs from what would be written (``tests/test_dvc_deps.py`` does the same).
"""

import importlib.util
import io
import modulefinder
from pathlib import Path

from pipeline.common.errors import PipelineError

ROOT = Path(__file__).resolve().parents[2]
#: the study (``dvc repro``) and the benchmarks (``dvc repro pipeline/bench/dvc.yaml``)
DVC_YAMLS = (ROOT / "dvc.yaml", ROOT / "pipeline" / "bench" / "dvc.yaml")
ORDER = ("foreach", "matrix", "do", "cmd", "wdir", "params", "outs", "metrics", "plots", "deps")
HEADER = ("# The pipeline/ entries of every stage's deps are written by `python -m pipeline dvc-deps` from the\n"
          "# stage's import closure (a test fails when they are stale); everything else here is edited by hand.\n")


def closure(module):
    """Repository-relative files of ``pipeline/`` that ``python -m pipeline`` running ``module`` imports."""
    finder = modulefinder.ModuleFinder(path=[str(ROOT)])
    finder.run_script(str(ROOT / "pipeline" / "__main__.py"))
    finder.import_hook(module)
    files = {ROOT / "pipeline" / "__main__.py"}
    files.update(Path(m.__file__) for name, m in finder.modules.items()
                 if m.__file__ and (name == "pipeline" or name.startswith("pipeline.")))
    return sorted(f.relative_to(ROOT).as_posix() for f in files)


def stage_module(cmd):
    """The module that a ``python -m pipeline <command> ...`` command runs: ``pipeline.stages.<command>``.

    The module is derived from the command's name, as the CLI derives it, and looked up with
    :func:`importlib.util.find_spec` (found, not imported), so this tool imports nothing of the CLI.
    """
    words = cmd.split()
    if words[:3] != ["python", "-m", "pipeline"] or len(words) < 4:
        raise PipelineError(f"dvc.yaml: stage command {cmd!r} is not `python -m pipeline <command>`")
    module = f"pipeline.stages.{words[3].replace('-', '_')}"
    if importlib.util.find_spec(module) is None:
        raise PipelineError(f"dvc.yaml: `{cmd}` runs no stage module ({module} does not exist)")
    return module


def _yaml():
    from ruamel.yaml import YAML

    y = YAML()
    y.indent(mapping=2, sequence=4, offset=2)
    y.width = 120
    return y


def _ordered(body, code):
    from ruamel.yaml.comments import CommentedMap, CommentedSeq

    deps = CommentedSeq([d for d in body.get("deps", []) if not str(d).startswith("pipeline/")] + code)
    out = CommentedMap()
    for key in ORDER:
        if key == "deps":
            out["deps"] = deps
        elif key in body:
            out[key] = body[key]
    for key in body:
        if key not in out:
            out[key] = body[key]
    return out


def _spaced(text):
    """One blank line before each stage, none inside one."""
    out = []
    for line in text.splitlines():
        if not line.strip():
            continue
        if line.startswith("  ") and not line.startswith("   ") and out and out[-1] != "stages:":
            out.append("")
        out.append(line)
    return "\n".join(out) + "\n"


def render(text):
    """dvc.yaml ``text`` with every stage's code deps written from its closure."""
    y = _yaml()
    doc = y.load(text)
    for name in list(doc["stages"]):
        stage = doc["stages"][name]
        body = stage["do"] if "do" in stage else stage
        body = _ordered(body, closure(stage_module(str(body["cmd"]))))
        if "do" in stage:
            stage["do"] = body
            doc["stages"][name] = _ordered(stage, [])
            del doc["stages"][name]["deps"]
        else:
            doc["stages"][name] = body
    buf = io.StringIO()
    y.dump(doc, buf)
    body = _spaced(buf.getvalue())
    if body.startswith(HEADER):
        body = body[len(HEADER):]
    return HEADER + body


def main(check=False):
    for path in DVC_YAMLS:
        name = path.relative_to(ROOT)
        text = path.read_text()
        new = render(text)
        if new == text:
            print(f"{name}: code deps up to date")
        elif check:
            raise PipelineError(f"{name}: code deps are stale; run `python -m pipeline dvc-deps`")
        else:
            tmp = path.with_suffix(".yaml.tmp")
            tmp.write_text(new)
            tmp.replace(path)
            print(f"{name}: code deps written")
