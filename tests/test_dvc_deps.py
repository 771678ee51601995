"""dvc.yaml says the truth about code, and the package's imports stay a tree a reader can follow.

Every stage lists the import closure of its module in pipeline/ (as the generator writes it).

A stage runs ``python -m pipeline <command>``: ``pipeline/__main__.py``, the CLI and
what they import, then the command's module (``pipeline.stages.<command>``) and
everything it imports, at module level or inside functions, within ``pipeline/``.
The closure is computed from the source with :mod:`ast`, independently of the
package's own import machinery; a package's ``__init__.py`` counts as imported
with it.  A dependency listed as a directory covers every file below it.
"""

import ast
import functools
from pathlib import Path

import pytest
import yaml

from pipeline.cli import STAGES

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "pipeline"


def module_file(name):
    """``pipeline.a.b`` -> its file (module or package ``__init__``), or None outside pipeline/."""
    if name != "pipeline" and not name.startswith("pipeline."):
        return None
    path = REPO.joinpath(*name.split("."))
    if path.with_suffix(".py").is_file():
        return path.with_suffix(".py")
    if (path / "__init__.py").is_file():
        return path / "__init__.py"
    return None


def imported_modules(path, dynamic=False):
    """Dotted names a file imports (``from pkg import name`` yields ``pkg.name`` too, in case it is a module).

    With ``dynamic``, the string literals of ``importlib.import_module("...")`` calls count too (the CLI loads
    its tools that way, so that a stage's closure holds only its own command).
    """
    tree = ast.parse(path.read_text())
    package = ".".join(path.relative_to(REPO).with_suffix("").parts)
    if path.name == "__init__.py":
        package = package.rsplit(".", 1)[0]
    else:
        package = package.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)
        elif dynamic and isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            f = node.func
            if (f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)) == "import_module":
                out.add(node.args[0].value)
    return out


def closure(module_names):
    """Files in pipeline/ reachable by imports from ``module_names`` (with the packages' ``__init__.py``)."""
    return set(_closure(tuple(module_names)))


@functools.lru_cache(maxsize=None)   # the files do not change within a run
def _closure(module_names):
    todo, seen = list(module_names), set()
    while todo:
        name = todo.pop()
        parts = name.split(".")
        # importing a.b.c runs a/__init__, a/b/__init__ first
        for i in range(1, len(parts) + 1):
            f = module_file(".".join(parts[:i]))
            if f is not None and f not in seen:
                seen.add(f)
                todo.extend(imported_modules(f))
    return frozenset(f.relative_to(REPO).as_posix() for f in seen)


def stage_module(cmd):
    """The module a ``python -m pipeline <command> ...`` stage command runs."""
    return STAGES[cmd.split()[3].replace("-", "_")]


DVC_YAMLS = ("dvc.yaml", "pipeline/bench/dvc.yaml")   # the study and the benchmarks


def stage_commands():
    out = {}
    for f in DVC_YAMLS:
        for name, st in yaml.safe_load((REPO / f).read_text())["stages"].items():
            body = st.get("do", st)
            out[f"{f}:{name}"] = (body["cmd"], [d for d in body.get("deps", []) if str(d).startswith("pipeline")])
    return out


def covered(path, deps):
    return any(path == d or path.startswith(d.rstrip("/") + "/") for d in deps)


def required(cmd):
    return closure(["pipeline.__main__", stage_module(cmd)])


@pytest.mark.parametrize("stage", sorted(stage_commands()))
def test_stage_lists_its_import_closure(stage):
    cmd, deps = stage_commands()[stage]
    missing = sorted(f for f in required(cmd) if not covered(f, deps))
    assert not missing, f"dvc.yaml stage {stage} does not list: {', '.join(missing)}"


def test_closure_follows_function_level_and_package_imports(tmp_path):
    # an independent check of the walker on this repository's own files: cli imports config at module level,
    # config imports errors; the stages module of ``mpc`` imports the MPC engine inside the package
    files = required("python -m pipeline mpc --scenario x --controller gp")
    for f in ("pipeline/__init__.py", "pipeline/__main__.py", "pipeline/cli.py", "pipeline/common/config.py",
              "pipeline/common/errors.py", "pipeline/stages/__init__.py", "pipeline/stages/mpc.py",
              "pipeline/mpc/__init__.py", "pipeline/mpc/engine.py", "pipeline/mpc/qp.py"):
        assert f in files, f
    assert "pipeline/stages/report.py" not in files


def test_dvc_yaml_code_deps_are_what_the_generator_writes():
    """dvc.yaml's pipeline/ deps are generated (``python -m pipeline dvc-deps``), by a second walker (modulefinder)."""
    from pipeline.devtools.dvc_deps import render

    for f in DVC_YAMLS:
        text = (REPO / f).read_text()
        assert render(text) == text, f"{f}: code deps are stale: run `python -m pipeline dvc-deps`"


def test_generated_deps_equal_the_ast_closure():
    """The generator's closure (modulefinder) and this test's (ast) agree file for file on every stage."""
    from pipeline.devtools.dvc_deps import closure

    for stage, (cmd, _) in stage_commands().items():
        assert closure(stage_module(cmd)) == sorted(required(cmd)), stage


def module_graph():
    """The import graph of pipeline/ (computed once per run; a copy)."""
    return {k: set(v) for k, v in _module_graph().items()}


@functools.lru_cache(maxsize=None)
def _module_graph():
    """``{module: {imported pipeline modules}}`` over every file of pipeline/ (function-level imports and
    ``import_module("...")`` literals included)."""
    graph = {}
    for f in PKG.rglob("*.py"):
        name = ".".join(f.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__")
        graph[name] = {m for m in imported_modules(f, dynamic=True) if module_file(m) is not None and m != name}
    return {k: {m for m in v if m in graph} for k, v in graph.items()}


def test_no_import_cycles():
    graph = module_graph()
    # packages import nothing here, so a package name on a path is only the parent of a module
    state, cycles = {}, []

    def visit(node, path):
        state[node] = "open"
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycles.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_the_cycle_check_sees_import_module_literals():
    # the CLI loads dvc-deps by string: seen by the graph of the cycle check, not by a stage's closure
    assert "pipeline.devtools.dvc_deps" in imported_modules(PKG / "cli.py", dynamic=True)
    assert "pipeline.devtools.dvc_deps" not in imported_modules(PKG / "cli.py")
    assert "pipeline.devtools.dvc_deps" in module_graph()["pipeline.cli"]


def layer(module):
    """The index in :data:`pipeline.LAYERS` of the package (or top-level module) ``module`` belongs to."""
    from pipeline import LAYERS

    top = module.split(".")[1] if "." in module else module
    assert top in LAYERS, f"{module}: its package {top!r} is not in pipeline.LAYERS"
    return LAYERS.index(top)


def test_no_module_imports_from_a_layer_above_its_own():
    """The packages are layered (``pipeline.LAYERS``, bottom first): a module imports its own layer and those below."""
    found = []
    for name, deps in module_graph().items():
        if name == "pipeline":
            continue
        found += [f"{name} -> {d}" for d in sorted(deps) if d != "pipeline" and layer(d) > layer(name)]
    assert not found, "imports from a layer above: " + ", ".join(found)


def test_no_stage_module_imports_another():
    for name, deps in module_graph().items():
        if name.startswith("pipeline.stages."):
            others = sorted(d for d in deps if d.startswith("pipeline.stages.") and d != name)
            assert not others, f"{name} imports {others}"


def test_no_private_name_imported_across_modules():
    found = []
    for f in list(PKG.rglob("*.py")) + list((REPO / "tests").glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("pipeline"):
                found += [f"{f.relative_to(REPO)}: {node.module}.{a.name}" for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
    assert not found, "private names imported: " + ", ".join(found)


def test_no_test_module_imports_another_or_conftest():
    """Tests share code through tests/helpers.py (and fixtures), never by importing a test module or conftest."""
    found = []
    for f in (REPO / "tests").glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            found += [f"{f.name}: {n}" for n in names if n == "conftest" or n.startswith("test_")]
    assert not found, "test modules imported: " + ", ".join(found)


# where the params file may be read: the stages and commands (the edge), the CLI, config itself, the bench-repro command
EDGE = ("pipeline/stages/", "pipeline/commands/", "pipeline/cli.py", "pipeline/common/config.py",
        "pipeline/devtools/", "pipeline/bench/repro.py")
#: functions below the edge with an argument named ``params`` that is not the params file: MLflow's run params
#: (tracking/runs.py), the signature mlflow's pyfunc models must have, and torch's parameters (gp/optimise.py)
NOT_THE_PARAMS_FILE = {("pipeline/tracking/runs.py", "log_run"), ("pipeline/tracking/runs.py", "_batch"),
                       ("pipeline/tracking/runs.py", "_log"), ("pipeline/tracking/pyfunc.py", "predict"),
                       ("pipeline/gp/optimise.py", "__init__")}


def params_reads(tree):
    """``[(line, enclosing function, what)]`` of every read of the params file in ``tree``: a
    ``config.section(...)`` / ``section(...)`` call, a function taking an argument named ``params``, or a
    subscript ``params[...]``."""
    out = []

    def visit(node, func):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                args = child.args.posonlyargs + child.args.args + child.args.kwonlyargs
                if any(a.arg == "params" for a in args):
                    out.append((child.lineno, child.name, "takes params"))
                visit(child, child.name)
                continue
            if isinstance(child, ast.Call):
                f = child.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
                if name == "section":
                    out.append((child.lineno, func, "section()"))
            if isinstance(child, ast.Subscript) and isinstance(child.value, ast.Name) and child.value.id == "params":
                out.append((child.lineno, func, "params[...]"))
            visit(child, func)

    visit(tree, None)
    return out


def test_below_the_stages_only_the_settings_read_the_params_file():
    """The params file is read at the stage's edge: below it, only a settings class's ``from_params`` reads it, and
    no function takes it (``params``) or indexes it."""
    found = []
    for f in PKG.rglob("*.py"):
        rel = f.relative_to(REPO).as_posix()
        if rel.startswith(EDGE):
            continue
        found += [f"{rel}:{line} ({func}: {what})" for line, func, what in params_reads(ast.parse(f.read_text()))
                  if func != "from_params" and (rel, func) not in NOT_THE_PARAMS_FILE]
    assert not found, "params read below the stages: " + ", ".join(found)


def test_the_params_guard_sees_each_kind_of_read():
    code = ("def f(p):\n    return config.section(p, 'mpc')\n"
            "def g(params):\n    return 1\n"
            "def h(x):\n    return params['seed']\n")
    assert params_reads(ast.parse(code)) == [(2, "f", "section()"), (3, "g", "takes params"), (6, "h", "params[...]")]
