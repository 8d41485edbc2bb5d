"""The core's tree shows its architecture (docs/design.md): packages with an ``__init__`` that
says what lives there, no private imports across modules, modules of readable size, and each
shared rule written once (sensor validity, GT validity, the default depth scale, the depth
space and the alignment methods, also in app/, the ``--depth-scale`` flag)."""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "glassrecon_core"
#: Modules allowed over MAX_LINES, with the reason (docs/design.md says the same).
LONG_MODULES: dict[str, str] = {}
MAX_LINES = 800


def _core_files() -> list[Path]:
    return sorted(CORE.rglob("*.py"))


def _tree(p: Path) -> ast.Module:
    return ast.parse(p.read_text(encoding="utf-8"), filename=str(p))


def _rel(p: Path) -> str:
    return p.relative_to(ROOT).as_posix()


def test_every_package_says_what_lives_there_and_exports_it() -> None:
    for init in sorted(CORE.rglob("__init__.py")):
        tree = _tree(init)
        doc = ast.get_docstring(tree)
        assert doc and len(doc) > 40, f"{_rel(init)}: no docstring saying what lives there"
        names = {t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets
                 if isinstance(t, ast.Name)}
        assert "__all__" in names, f"{_rel(init)}: no __all__"
        mod = importlib.import_module(".".join(init.relative_to(ROOT).parent.parts))
        missing = [n for n in mod.__all__  # a name, or a submodule imported on demand
                   if not hasattr(mod, n) and not (init.parent / f"{n}.py").is_file()]
        assert not missing, f"{_rel(init)}: __all__ names {missing} it does not define"


def test_the_public_face() -> None:
    import glassrecon_core as gr

    for name in ("Intrinsics", "Plane", "fit_plane", "load_sample", "write_sample", "build_ground_truth",
                 "align", "AlignRequest", "Alignment", "evaluate_sample", "depth_metrics", "Space",
                 "Method", "GlassReconError", "__version__"):
        assert name in gr.__all__ and hasattr(gr, name), name
    assert "gr.align(" in (gr.__doc__ or "")


def test_no_public_name_shadows_a_module() -> None:
    """``glassrecon_core.align`` is the function: a module of that name would be unreachable
    as ``import glassrecon_core.align as m`` (hence the package alignment/)."""
    import glassrecon_core as gr

    modules = {p.stem for p in CORE.glob("*.py")} | {p.parent.name for p in CORE.glob("*/__init__.py")}
    assert sorted(set(gr.__all__) & modules) == []


def test_no_core_module_imports_a_private_name() -> None:
    bad = []
    for p in _core_files():
        for node in ast.walk(_tree(p)):
            if isinstance(node, ast.ImportFrom):
                bad += [f"{_rel(p)}:{node.lineno}: {a.name}" for a in node.names
                        if a.name.startswith("_") and not a.name.startswith("__")]
    assert bad == []


def test_core_modules_are_of_readable_size() -> None:
    long = {_rel(p): n for p in _core_files()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert set(long) <= set(LONG_MODULES), long


def _attr_names(node: ast.AST) -> set[str]:
    return {n.attr for n in ast.walk(node) if isinstance(n, ast.Attribute)} | {
        n.id for n in ast.walk(node) if isinstance(n, ast.Name)}


def test_validity_rules_are_written_once() -> None:
    where: dict[str, list[str]] = {"DEPTH_VALID_MIN_M": [], "DEPTH_VALID_MAX_M": [], "GT_VALID_MIN_M": []}
    for p in _core_files():
        for node in ast.walk(_tree(p)):
            if isinstance(node, ast.Compare):
                for name in _attr_names(node) & set(where):
                    where[name].append(_rel(p))
    assert {k: sorted(set(v)) for k, v in where.items()} == {
        k: ["glassrecon_core/conventions.py"] for k in where}


def _literal_args(node: ast.Subscript) -> tuple[object, ...] | None:
    if not (isinstance(node.value, ast.Name) and node.value.id == "Literal"):
        return None
    elts = node.slice.elts if isinstance(node.slice, ast.Tuple) else [node.slice]
    if not all(isinstance(e, ast.Constant) for e in elts):
        return None
    return tuple(e.value for e in elts)  # type: ignore[attr-defined]


def test_space_and_method_are_declared_once() -> None:
    found: dict[tuple[object, ...], list[str]] = {}
    for p in [*_core_files(), *sorted((ROOT / "app").rglob("*.py"))]:
        for node in ast.walk(_tree(p)):
            if isinstance(node, ast.Subscript) and (args := _literal_args(node)) is not None:
                found.setdefault(tuple(sorted(map(str, args))), []).append(_rel(p))
    assert found[("depth", "disparity")] == ["glassrecon_core/conventions.py"]
    methods = [k for k in found if {"global", "local", "robust"} <= set(k)]
    assert len(methods) == 1 and len(found[methods[0]]) == 1, {k: found[k] for k in methods}


def test_the_default_depth_scale_is_one_constant() -> None:
    hits = []
    for p in [*_core_files(), *sorted((ROOT / "app" / "cli").glob("*.py"))]:
        for node in ast.walk(_tree(p)):
            if isinstance(node, ast.Constant):
                v = node.value
                if (isinstance(v, int | float) and not isinstance(v, bool) and v == 4000) or (
                        isinstance(v, str) and "4000" in v):
                    hits.append(f"{_rel(p)}:{node.lineno}")
    assert len(hits) == 1 and hits[0].startswith("glassrecon_core/io/dataset.py:"), hits


def test_the_depth_scale_flag_is_declared_once() -> None:
    hits = []
    for p in sorted((ROOT / "app" / "cli").glob("*.py")):
        for node in ast.walk(_tree(p)):
            if isinstance(node, ast.Call) and any(
                    isinstance(a, ast.Constant) and a.value == "--depth-scale" for a in node.args):
                hits.append(_rel(p))
    assert sorted(set(hits)) == ["app/cli/common.py"]


def test_every_fit_warning_code_is_listed_and_has_a_sentence_on_the_page() -> None:
    """The codes the ground truth emits are FIT_WARNING_CODES, and the annotate page words
    each one (static/js/fit_feedback.js), so no annotator sees a bare code."""
    import re

    from glassrecon_core.groundtruth import FIT_WARNING_CODES

    core = (ROOT / "glassrecon_core" / "groundtruth.py").read_text()
    emitted = set(re.findall(r'FitWarning\(\s*"([a-z_]+)"', core))
    assert emitted and emitted <= set(FIT_WARNING_CODES), emitted - set(FIT_WARNING_CODES)
    js = (ROOT / "static" / "js" / "fit_feedback.js").read_text()
    worded = set(re.findall(r'case "([a-z_]+)":', js))
    assert set(FIT_WARNING_CODES) <= worded, set(FIT_WARNING_CODES) - worded


MAX_FUNCTION_LINES = 150


def _long_functions(files: list[Path], limit: int) -> list[str]:
    """``path:line name (N lines)`` of each top-level function or method over ``limit`` lines,
    its nested functions and classes counted inside it (a closure is part of its parent)."""
    long: list[str] = []

    def visit(node: ast.AST, p: Path) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                n = (child.end_lineno or child.lineno) - child.lineno + 1
                if n > limit:
                    long.append(f"{_rel(p)}:{child.lineno} {child.name} ({n} lines)")
            else:  # a class body, an if at module level: its functions are top-level ones
                visit(child, p)

    for p in files:
        visit(_tree(p), p)
    return long


def test_no_function_is_over_150_lines() -> None:
    """No function in glassrecon_core/ or app/ is over 150 lines (docstring and nested
    functions included): a long one is split into named stages (docs/design.md)."""
    files = [*_core_files(), *sorted((ROOT / "app").rglob("*.py"))]
    long = _long_functions(files, MAX_FUNCTION_LINES)
    print("\n".join(long))  # noqa: T201 - the offenders, for the one reading the failure
    assert long == [], long


#: A command-line flag in a message: ``--max-dt``, or ``--`` before a formatted name.
_FLAG = re.compile(r"(?<![\w-])--([a-z]|$)")


def _raised_texts(node: ast.Raise) -> list[str]:
    """The string constants of a raise statement's exception (the parts of an f-string)."""
    return [c.value for c in ast.walk(node.exc) if isinstance(c, ast.Constant)
            and isinstance(c.value, str)] if node.exc is not None else []


def _flag_raises(files: list[Path]) -> list[str]:
    """``path:line text`` of each raise whose message names a command-line flag."""
    bad = []
    for p in files:
        for node in ast.walk(_tree(p)):
            if isinstance(node, ast.Raise):
                bad += [f"{_rel(p)}:{node.lineno}: {t!r}" for t in _raised_texts(node) if _FLAG.search(t)]
    return bad


def _docstrings(tree: ast.Module) -> set[int]:
    return {id(n.body[0].value) for n in ast.walk(tree)
            if isinstance(n, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
            and n.body and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}


def test_no_library_error_names_a_command_line_flag() -> None:
    """The library's errors name its parameters (```max_dt_s```), never the CLI's flags
    (``--max-dt``): the CLI says them as flags (``app.cli.common.library_flags``). Every
    raise in glassrecon_core is checked, and every other string in it but docstrings (a
    message built before its raise, a skipped frame's reason, a report's line)."""
    bad = _flag_raises(_core_files())
    for p in _core_files():
        tree = _tree(p)
        docs = _docstrings(tree)
        bad += [f"{_rel(p)}:{c.lineno}: {c.value!r}" for c in ast.walk(tree)
                if isinstance(c, ast.Constant) and isinstance(c.value, str) and id(c) not in docs
                and _FLAG.search(c.value)]
    print("\n".join(sorted(set(bad))))  # noqa: T201
    assert sorted(set(bad)) == []


def test_the_flag_check_sees_a_flag() -> None:
    tree = ast.parse('raise E(f"--{name} must be finite")\nraise E("a larger --max-dt")\nraise E("a - b")')
    texts = [t for n in tree.body if isinstance(n, ast.Raise) for t in _raised_texts(n)]
    assert [bool(_FLAG.search(t)) for t in texts] == [True, False, True, False]
