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
