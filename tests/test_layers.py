"""The core library never imports the web, 3D or storage layers (design: imports point down)."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parents[1] / "glassrecon_core"
FORBIDDEN = {"fastapi", "viser", "sqlalchemy", "app", "starlette", "alembic", "uvicorn"}
#: What the ``server`` extra brings: the core and the core-only commands must run without it.
WEB_STACK = ("fastapi", "starlette", "sqlalchemy", "alembic", "viser", "pydantic", "pydantic_settings",
             "uvicorn", "msgspec", "websockets", "multipart", "python_multipart", "swagger_ui_bundle")
#: Python run first in a subprocess: every import of the web stack fails as if not installed.
BLOCKER = f"""
import importlib.abc, sys
class _NotInstalled(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {WEB_STACK!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, _NotInstalled())
"""


def _imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    roots: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


def test_core_sources_import_no_upper_layer() -> None:
    offenders = {
        str(p.relative_to(CORE.parent)): sorted(_imported_roots(p) & FORBIDDEN)
        for p in CORE.rglob("*.py")
        if _imported_roots(p) & FORBIDDEN
    }
    assert offenders == {}


def _core_modules() -> list[str]:
    """Dotted names of every module of the core, its subpackages included."""
    out = []
    for p in sorted(CORE.rglob("*.py")):
        parts = p.relative_to(CORE.parent).with_suffix("").parts
        out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


def test_importing_every_core_module_loads_no_upper_layer() -> None:
    modules = _core_modules()
    assert "glassrecon_core.io.dataset" in modules and "glassrecon_core.alignment" in modules
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {sorted(FORBIDDEN)!r})\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_checker_catches_a_forbidden_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import os\nfrom fastapi import FastAPI\n", encoding="utf-8")
    assert _imported_roots(bad) & FORBIDDEN == {"fastapi"}


def _without_web_stack(code: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(CORE.parent), "GLASSRECON_NO_PROGRESS": "1"}
    return subprocess.run([sys.executable, "-c", BLOCKER + code, *args], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=300, check=False)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return _without_web_stack("from app.cli import main\nsys.exit(main(sys.argv[1:]))\n", *args)


def test_the_blocker_blocks() -> None:
    out = _without_web_stack("import fastapi\n")
    assert out.returncode != 0 and "No module named 'fastapi'" in out.stderr


def test_core_imports_without_the_web_stack() -> None:
    code = (
        "import importlib\n"
        f"for m in {_core_modules()!r}: importlib.import_module(m)\n"
        "import glassrecon_core as g\n"
        "print(len(g.__all__))\n"
    )
    out = _without_web_stack(code)
    assert out.returncode == 0, out.stderr[-3000:]
    assert int(out.stdout.strip()) > 10


@pytest.mark.slow
def test_core_only_commands_run_without_the_web_stack(tmp_path: Path) -> None:
    data = tmp_path / "data"
    synth = _cli("synth", str(data), "--count", "2", "--seed", "1", "--width", "64", "--height", "48")
    assert synth.returncode == 0, synth.stderr[-3000:]
    report = tmp_path / "eval.json"
    ev = _cli("eval", str(data), "--prior", "synthetic-depth", "--methods", "global,robust",
              "--json", str(report))
    assert ev.returncode == 0, ev.stderr[-3000:]
    assert "global" in ev.stdout and report.is_file()
    gt = _cli("groundtruth", str(data))
    assert gt.returncode == 0, gt.stderr[-3000:]


def test_serve_without_the_web_stack_names_the_server_extra(tmp_path: Path) -> None:
    (tmp_path / "images").mkdir()
    out = _cli("serve", str(tmp_path))
    assert out.returncode == 2, out.stderr[-3000:]
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "glassrecon serve: error:" in lines[0], out.stderr
    assert "glassrecon[server]" in lines[0]


# ----------------------------------------------------------------------------- the import graph

ROOT = CORE.parent
#: How an import is made: at module level, inside a function (lazy: runs on first call), or
#: under ``if TYPE_CHECKING:`` (never runs: for the type checker only).
TOP, LAZY, TYPING = "top", "lazy", "typing"
#: Arrows that must not come back (issue 25): (importer prefix, imported prefix, why). A
#: prefix names a module and its submodules. Checked for every kind of import, the
#: TYPE_CHECKING ones included (a type from a layer above is a dependency on it too).
FORBIDDEN_ARROWS = (
    ("app.services", "app.cli", "the services are below the CLI (the executor is app.executor)"),
    ("app.services", "app.viewer", "the services do not build the 3D view: create_app does"),
    ("app.urls", "app.routes", "app.urls takes the route table from create_app"),
    ("app.urls", "app.viewer", "app.urls takes the route table from create_app (no relay)"),
    ("app.executor", "app.cli", "the executor is below the CLI and the jobs that share it"),
    ("app.cli.executor", "app.cli.dask_storage", "the old 2-file loop"),
    ("app.cli.dask_storage", "app.cli.executor", "the old 2-file loop"),
    ("glassrecon_core", "app", "the core is below the app"),
)


def _module_names(root: Path, packages: tuple[str, ...]) -> dict[str, Path]:
    out = {}
    for pkg in packages:
        for p in sorted((root / pkg).rglob("*.py")):
            parts = p.relative_to(root).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


class _Imports(ast.NodeVisitor):
    """The modules of ``known`` one file imports, each with how (TOP, LAZY, TYPING):
    ``import a.b``, ``from a import b`` (module a.b when it is one, else a), relative
    imports resolved, and ``importlib.import_module("a.b")`` with a literal name. A
    module's import of its own package (Python runs a package's __init__ before its
    submodules) is not an arrow: it would make every package that re-exports a loop."""

    def __init__(self, name: str, is_package: bool, known: dict[str, Path]) -> None:
        self.name, self.known = name, known
        self.package = name if is_package else name.rpartition(".")[0]
        self.found: dict[str, str] = {}
        self._depth = 0  # functions we are in
        self._typing = 0  # TYPE_CHECKING blocks we are in

    def _resolve(self, dotted: str) -> str | None:
        while dotted and dotted not in self.known:
            dotted = dotted.rpartition(".")[0]
        return dotted or None

    def _add(self, dotted: str | None) -> None:
        target = self._resolve(dotted) if dotted else None
        if target is None or target == self.name or self.name.startswith(target + "."):
            return
        kind = TYPING if self._typing else LAZY if self._depth else TOP
        order = (TOP, LAZY, TYPING)
        if target not in self.found or order.index(kind) < order.index(self.found[target]):
            self.found[target] = kind

    def visit_FunctionDef(self, node: ast.FunctionDef | ast.AsyncFunctionDef) -> None:
        self._depth += 1
        self.generic_visit(node)
        self._depth -= 1

    visit_AsyncFunctionDef = visit_FunctionDef  # noqa: N815 - ast.NodeVisitor's naming

    def visit_If(self, node: ast.If) -> None:
        if _is_type_checking(node.test):
            self._typing += 1
            for child in node.body:
                self.visit(child)
            self._typing -= 1
            for child in node.orelse:
                self.visit(child)
        else:
            self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self._add(alias.name)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:
            base = self.package.split(".")
            base = base[:len(base) - (node.level - 1)]
            module = ".".join([*base, *([node.module] if node.module else [])])
        else:
            module = node.module or ""
        for alias in node.names:
            full = f"{module}.{alias.name}"
            self._add(full if full in self.known else module)

    def visit_Call(self, node: ast.Call) -> None:
        f = node.func
        if ((isinstance(f, ast.Attribute) and f.attr == "import_module")
                or (isinstance(f, ast.Name) and f.id == "import_module")) and node.args:
            arg = node.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                self._add(arg.value)
        self.generic_visit(node)


def import_graph(root: Path = ROOT, packages: tuple[str, ...] = ("glassrecon_core", "app")
                 ) -> dict[str, dict[str, str]]:
    """{module: {imported module: TOP | LAZY | TYPING}} over the packages' sources."""
    known = _module_names(root, packages)
    graph = {}
    for name, path in known.items():
        v = _Imports(name, path.name == "__init__.py", known)
        v.visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
        graph[name] = v.found
    return graph


def find_cycle(graph: dict[str, dict[str, str]], kinds: tuple[str, ...] = (TOP, LAZY)) -> list[str]:
    """One import loop over the imports of ``kinds``, as [a, b, ..., a]; [] when none."""
    edges = {m: sorted(t for t, k in out.items() if k in kinds and t in graph)
             for m, out in graph.items()}
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str]:
        state[m] = 1
        path.append(m)
        for t in edges[m]:
            if state.get(t) == 1:
                return [*path[path.index(t):], t]
            if t not in state and (found := visit(t)):
                return found
        path.pop()
        state[m] = 2
        return []

    for m in sorted(edges):
        if m not in state and (found := visit(m)):
            return found
    return []


def _matches(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def forbidden_arrows(graph: dict[str, dict[str, str]]) -> list[str]:
    return [f"{m} -> {t} ({k} import): {why}"
            for m, out in sorted(graph.items()) for t, k in sorted(out.items())
            for src, dst, why in FORBIDDEN_ARROWS if _matches(m, src) and _matches(t, dst)]


def test_the_import_graph_of_core_and_app_has_no_cycle() -> None:
    """Module-level and lazy (in-function) imports count: a lazy import hides a loop from
    Python, not from the design. TYPE_CHECKING imports never run and are left out here
    (the arrows test below checks them)."""
    graph = import_graph()
    assert "app.services.jobs" in graph and "glassrecon_core.io.dataset" in graph
    cycle = find_cycle(graph)
    assert cycle == [], "import loop: " + " -> ".join(
        f"{a} ({graph[a][b]})" if b else a for a, b in zip(cycle, [*cycle[1:], None], strict=True))


def test_no_old_arrow_comes_back() -> None:
    bad = forbidden_arrows(import_graph())
    assert bad == [], "forbidden imports:\n" + "\n".join(bad)


def test_the_graph_sees_lazy_and_type_checking_imports(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from .a import f\n", encoding="utf-8")
    (pkg / "a.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg.sub import c\n"
        "def f():\n    from . import b\n    return b\n", encoding="utf-8")
    (pkg / "b.py").write_text("import pkg.sub.c\n", encoding="utf-8")
    (pkg / "sub" / "__init__.py").write_text("", encoding="utf-8")
    (pkg / "sub" / "c.py").write_text(
        "import importlib\ndef g():\n    return importlib.import_module('pkg.a')\n", encoding="utf-8")
    graph = import_graph(tmp_path, ("pkg",))
    assert graph["pkg"] == {"pkg.a": TOP}
    assert graph["pkg.a"] == {"pkg.b": LAZY, "pkg.sub.c": TYPING}
    assert graph["pkg.b"] == {"pkg.sub.c": TOP}
    assert graph["pkg.sub.c"] == {"pkg.a": LAZY}
    assert find_cycle(graph) == ["pkg.a", "pkg.b", "pkg.sub.c", "pkg.a"]
    assert find_cycle(graph, (TOP,)) == []
    assert find_cycle({"x": {"y": TYPING}, "y": {"x": TOP}}) == []  # never runs: no loop
    bad = {"app.services.jobs": {"app.cli.executor": LAZY}, "app.cli.executor": {}}
    assert forbidden_arrows(bad) == [
        "app.services.jobs -> app.cli.executor (lazy import): the services are below the CLI "
        "(the executor is app.executor)"]
