"""The layout rules of ``docs/architecture.md``, checked on the imports of every module (ast).

- Layers: algorithm modules never import the run directory, argparse, the interfaces, the figures
  or the stages; a stage module imports neither the interfaces nor another stage.
- Subjects: ``flume.tracking``, ``flume.lines``, ``flume.velocity`` and ``flume.statistics`` never
  import each other; only the shared core at the top of ``flume/`` ties them.
- No import cycle among the modules of ``flume``, ``model`` and ``data_synthetic``, imports inside
  functions included (a lazy import hides a cycle from the interpreter, not from the design).
- No import of a sibling module inside a function unless a comment on its line says why.
- No module of ``flume`` or ``model`` over 800 lines; no two modules of ``flume`` share a name
  unless they are the algorithm, the figures and the stage of one subject.
- ``import flume`` and ``import flume.cli`` load none of the heavy libraries.
"""

from __future__ import annotations

import ast
import io
import subprocess
import sys
import tokenize
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("flume", "model", "data_synthetic")

#: what the algorithm layer may not import (a module or anything below it)
NOT_IN_ALGORITHMS = (
    "argparse",
    "flume.rundir",
    "flume.cli",
    "flume.pipeline",
    "flume.plots",
    "flume.stages",
    "flume.campaign",
    "flume.report",
)
#: modules of flume that are not algorithm modules (with what is below them): interfaces, stages,
#: figures, the run directory; and the package itself (docstring and version)
NOT_ALGORITHMS = (
    "flume.__main__",
    "flume.cli",
    "flume.pipeline",
    "flume.report",
    "flume.rundir",
    "flume.campaign",
    "flume.stages",
    "flume.plots",
)


@dataclass(frozen=True)
class Import:
    module: str  # the importing module
    target: str  # the imported module (or the package, for ``from package import name``)
    names: tuple[str, ...]  # the names of a ``from`` import
    line: int
    top_level: bool  # at module level (not inside a function or class body)
    type_checking: bool  # under ``if TYPE_CHECKING:``
    commented: bool  # a comment on one of its lines


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _comment_lines(source: str) -> set[int]:
    tokens = tokenize.generate_tokens(io.StringIO(source).readline)
    return {t.start[0] for t in tokens if t.type == tokenize.COMMENT}


def _imports(path: Path) -> list[Import]:
    source = path.read_text(encoding="utf-8")
    return _imports_of(source, _module_name(path), path.name == "__init__.py")


def _imports_of(source: str, module: str, is_package: bool) -> list[Import]:
    tree = ast.parse(source)
    comments = _comment_lines(source)
    package = module if is_package else module.rpartition(".")[0]
    out: list[Import] = []

    def visit(node: ast.AST, top: bool, tc: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(
                child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef | ast.Lambda
            ):
                visit(child, False, tc)
                continue
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                visit(child, top, True)
                continue
            if isinstance(child, ast.Import | ast.ImportFrom):
                lines = range(child.lineno, (child.end_lineno or child.lineno) + 1)
                commented = any(n in comments for n in lines)
                if isinstance(child, ast.Import):
                    for alias in child.names:
                        out.append(Import(module, alias.name, (), child.lineno, top, tc, commented))
                else:
                    base = child.module or ""
                    if child.level:
                        pkg = package.split(".")
                        pkg = pkg[: len(pkg) - child.level + 1]
                        base = ".".join([*pkg, base] if base else pkg)
                    names = tuple(a.name for a in child.names)
                    out.append(Import(module, base, names, child.lineno, top, tc, commented))
                continue
            visit(child, top, tc)

    visit(tree, True, False)
    return out


def _modules() -> dict[str, Path]:
    files = [p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]
    return {_module_name(p): p for p in files if "__pycache__" not in p.parts}


MODULES = _modules()
IMPORTS = {name: _imports(path) for name, path in MODULES.items()}


def _targets(imp: Import) -> list[str]:
    """The modules an import brings in: ``from pkg import mod`` is the module ``pkg.mod``."""
    subs = [f"{imp.target}.{n}" for n in imp.names if f"{imp.target}.{n}" in MODULES]
    return subs or [imp.target]


def _within(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _where(imp: Import) -> str:
    return f"{MODULES[imp.module].relative_to(ROOT)}:{imp.line}"


def test_imports_are_read_with_their_place_and_comment():
    source = (
        "from typing import TYPE_CHECKING\n"
        "from . import b\n"
        "if TYPE_CHECKING:\n"
        "    from flume.config import Experiment\n"
        "def f():\n"
        "    from flume.io import open_recording  # lazy: why\n"
        "    import model.cli\n"
    )
    imps = _imports_of(source, "flume.stages.a", is_package=False)
    by_target = {i.target: i for i in imps}
    assert by_target["flume.stages"].names == ("b",) and by_target["flume.stages"].top_level
    assert by_target["flume.config"].type_checking
    assert not by_target["flume.io"].top_level and by_target["flume.io"].commented
    assert not by_target["model.cli"].top_level and not by_target["model.cli"].commented


def test_the_modules_are_found():
    assert {"flume.tracking.every_bead", "flume.stages.track", "flume.cli", "model.cli"} <= set(
        MODULES
    )
    assert any(_within(m, ["flume.campaign"]) and m != "flume.campaign" for m in MODULES)


def test_algorithm_modules_import_no_run_directory_interface_figure_or_stage():
    algorithms = [m for m in MODULES if m.startswith("flume.") and not _within(m, NOT_ALGORITHMS)]
    assert "flume.tracking.every_bead" in algorithms and "flume.hydraulics" in algorithms
    bad = [
        f"{_where(imp)}: {imp.module} imports {t}"
        for m in algorithms
        for imp in IMPORTS[m]
        for t in _targets(imp)
        if _within(t, NOT_IN_ALGORITHMS)
    ]
    assert not bad, "algorithm modules must not import these:\n" + "\n".join(bad)


def test_stage_modules_import_no_interface_nor_another_stage():
    stages = [m for m in MODULES if m.startswith("flume.stages.")]
    assert len(stages) >= 5
    bad = [
        f"{_where(imp)}: {imp.module} imports {t}"
        for m in stages
        for imp in IMPORTS[m]
        for t in _targets(imp)
        if _within(t, ["flume.cli", "flume.pipeline", "flume.campaign", "flume.report"])
        or (_within(t, ["flume.stages"]) and t != m)
    ]
    assert not bad, "a stage imports neither the interfaces nor another stage:\n" + "\n".join(bad)


def test_figures_import_no_interface_or_stage():
    plots = [m for m in MODULES if _within(m, ["flume.plots"])]
    bad = [
        f"{_where(imp)}: {imp.module} imports {t}"
        for m in plots
        for imp in IMPORTS[m]
        for t in _targets(imp)
        if _within(t, ["argparse", "flume.cli", "flume.pipeline", "flume.stages", "flume.campaign"])
    ]
    assert not bad, "figures import neither the interfaces nor the stages:\n" + "\n".join(bad)


def _graph(*, in_functions: bool = True) -> dict[str, set[str]]:
    """Module -> the modules it imports (under ``if TYPE_CHECKING:`` left out: never executed)."""
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for m, imps in IMPORTS.items():
        for imp in imps:
            if imp.type_checking or not (imp.top_level or in_functions):
                continue
            for t in _targets(imp):
                if t in MODULES and t != m:
                    graph[m].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_cycle_detection_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle():
    cycles = _cycles(_graph(in_functions=True))
    assert not cycles, "import cycles (imports inside functions included):\n" + "\n".join(
        " <-> ".join(c) for c in cycles
    )


@pytest.mark.parametrize("package", PACKAGES)
def test_no_silent_in_function_import_of_a_sibling_module(package):
    bad = [
        f"{_where(imp)}: {imp.target}"
        for m, imps in IMPORTS.items()
        if _within(m, [package])
        for imp in imps
        if not imp.top_level and not imp.commented and _within(imp.target, PACKAGES)
    ]
    assert not bad, (
        "in-function imports of sibling modules need a comment on their line saying why "
        "(e.g. '# lazy: ...'), or move to the top of the module:\n" + "\n".join(bad)
    )


#: what the command line must start without (each takes 0.1-1 s to import)
HEAVY_LIBRARIES = ("matplotlib", "trackpy", "skimage", "scipy", "cv2")


@pytest.mark.parametrize("module", ["flume", "flume.cli", "flume.stages", "flume.pipeline"])
def test_the_command_line_imports_no_heavy_library(module):
    """``import flume.cli`` (what ``flume --help`` runs) and ``import flume`` load none of the heavy
    libraries: the stage table lives in light modules, the algorithms load when a stage runs. A
    fresh interpreter, so that no other test has imported them already."""
    code = (
        f"import sys, {module}\nprint(','.join(m for m in {HEAVY_LIBRARIES!r} if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "", f"import {module} loads {out.stdout.strip()}"


#: the subject packages of flume, each importing only the shared core (and itself)
SUBJECTS = ("flume.tracking", "flume.lines", "flume.velocity", "flume.statistics")


def test_the_subjects_import_only_the_shared_core():
    mods = {m: s for m in MODULES for s in SUBJECTS if _within(m, [s])}
    assert {"flume.tracking.refine", "flume.lines.bedline", "flume.velocity.profile"} <= set(mods)
    bad = [
        f"{_where(imp)}: {imp.module} imports {t}"
        for m, subject in mods.items()
        for imp in IMPORTS[m]
        for t in _targets(imp)
        if _within(t, [s for s in SUBJECTS if s != subject])
    ]
    assert not bad, "a subject imports another subject:\n" + "\n".join(bad)


MAX_LINES = 800


def test_no_module_over_800_lines():
    lines = {
        str(path.relative_to(ROOT)): len(path.read_text(encoding="utf-8").splitlines())
        for path in MODULES.values()
    }
    long = {path: n for path, n in lines.items() if n > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_module_names_say_what_they_hold():
    """Two modules of flume share a name only as the algorithm, the figures and the stage of one
    subject (``flume.lines``, ``flume.plots.lines``, ``flume.stages.lines``)."""
    by_name: dict[str, list[str]] = {}
    for m in MODULES:
        if m.startswith("flume.") and not m.endswith(("__main__", "__init__")):
            by_name.setdefault(m.rpartition(".")[2], []).append(m)
    roles = ("flume.plots.", "flume.stages.")
    bad = {
        name: mods
        for name, mods in by_name.items()
        if len([m for m in mods if not m.startswith(roles)]) > 1
        or len([m for m in mods if m.startswith("flume.plots.")]) > 1
    }
    assert not bad, f"modules sharing a name: {bad}"


def test_public_names_stay_what_they_are_once_every_submodule_is_imported():
    """A lazy package's function named like its submodule turns into that module once the
    submodule is imported (Python sets the attribute), so ``from pkg import name`` would change
    meaning with import order."""
    import importlib
    import types

    for name in MODULES:
        if not name.endswith("__main__"):  # running it would start the command line
            importlib.import_module(name)
    turned = [
        f"{name}.{n}"
        for name, path in MODULES.items()
        if path.name == "__init__.py"
        for n in getattr(sys.modules[name], "__all__", ())
        if isinstance(getattr(sys.modules[name], n), types.ModuleType)
    ]
    assert not turned, f"public names that became submodules: {turned}"
