"""The import contract (docs/design.md, "Layers"): the layers from the base types up to the
commands, checked on the source with ``ast`` (every import, module level and inside
functions; ``if TYPE_CHECKING:`` blocks do not count). Exceptions are listed with why; a
listed exception that no longer occurs fails too, so the lists only shrink."""

from __future__ import annotations

import ast
import collections
from pathlib import Path

from loadcam.cli import SUBCOMMANDS

ROOT = Path(__file__).resolve().parents[1] / "loadcam"

# The base: nothing in loadcam below them; they import only each other.
BASE = {"loadcam", "loadcam.errors", "loadcam.schema", "loadcam.types", "loadcam.timing"}
# Pure code: no OpenCV, Zenoh, serial port, argument parsing or YAML.
PURE = ("loadcam.geometry", "loadcam.control.laws", "loadcam.control.step",
        "loadcam.control.swing", "loadcam.control.trajectory", "loadcam.control.modes",
        "loadcam.control.inputs", "loadcam.schema")  # fmt: skip
IMPURE = {"cv2", "zenoh", "serial", "argparse", "yaml"}

# Command modules imported by another module than the entry point (loadcam.cli).
COMMAND_IMPORTS: set[tuple[str, str]] = set()
# Package-level cycles still to break (package = loadcam.<first part>).
CYCLES: set[tuple[str, str]] = set()
# Pure modules that still import an impure package.
IMPURE_EXCEPTIONS: set[tuple[str, str]] = set()
# Imports of loadcam modules inside functions (they hide the dependency graph): allowed
# for heavy modules a command may not need: a frame source's module when that source is
# opened (capture.open_source), the renderers, MuJoCo. The number may only fall.
MAX_FUNCTION_LEVEL = 6  # (importing module, imported module) pairs


def _modules() -> dict[str, Path]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _imports() -> tuple[dict[str, set[str]], list[tuple[str, str]]]:
    """module -> every module it imports; and the function-level loadcam imports."""
    mods = _modules()
    graph: dict[str, set[str]] = collections.defaultdict(set)
    in_functions: list[tuple[str, str]] = []

    def targets(mod: str, node: ast.Import | ast.ImportFrom) -> list[str]:
        if isinstance(node, ast.Import):
            return [a.name for a in node.names]
        base = node.module or ""
        if node.level:
            pkg = mod.split(".") if mods[mod].name == "__init__.py" else mod.split(".")[:-1]
            pkg = pkg[: len(pkg) - node.level + 1]
            base = ".".join([*pkg, base] if base else pkg)
        return [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]

    for mod, path in mods.items():

        def visit(node: ast.AST, in_function: bool, mod: str = mod) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.Import | ast.ImportFrom):
                    for t in targets(mod, child):
                        graph[mod].add(t)
                        if in_function and t.startswith("loadcam"):
                            in_functions.append((mod, t))
                elif isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                    continue
                else:
                    nested = isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
                    visit(child, in_function or nested)

        visit(ast.parse(path.read_text(encoding="utf-8")), False)
    return graph, in_functions


GRAPH, IN_FUNCTIONS = _imports()


def _package(mod: str) -> str:
    return ".".join(mod.split(".")[:2])


def test_the_base_imports_nothing_above_it():
    bad = [
        (m, t)
        for m in BASE | {"loadcam.config"}
        for t in GRAPH.get(m, ())
        if t.startswith("loadcam") and t not in BASE
    ]
    assert bad == [], f"the base (and config) must not import the rest of loadcam: {bad}"


def test_pure_modules_import_no_io_or_command_line():
    found = {
        (m, t.split(".")[0])
        for m, ts in GRAPH.items()
        if m.startswith(PURE)
        for t in ts
        if t.split(".")[0] in IMPURE
    }
    assert found - IMPURE_EXCEPTIONS == set(), "pure code imports I/O or CLI packages"
    assert IMPURE_EXCEPTIONS - found == set(), "an exception is gone: remove it from the list"


def test_command_modules_are_imported_only_by_the_entry_point():
    commands = {module for module, _help in SUBCOMMANDS.values()}
    found = {(m, t) for m, ts in GRAPH.items() if m != "loadcam.cli" for t in ts if t in commands}
    assert found - COMMAND_IMPORTS == set(), "a module imports a command module"
    assert COMMAND_IMPORTS - found == set(), "an exception is gone: remove it from the list"


def test_no_new_cycles_between_packages():
    edges: dict[str, set[str]] = collections.defaultdict(set)
    for m, ts in GRAPH.items():
        for t in ts:
            if t.startswith("loadcam.") and _package(t) != _package(m):
                edges[_package(m)].add(_package(t))
    found = {(a, b) for a in edges for b in edges[a] if a < b and a in edges.get(b, ())}
    assert found - CYCLES == set(), "a new import cycle between packages"
    assert CYCLES - found == set(), "a cycle is broken: remove it from the list"


def test_function_level_imports_only_fall():
    n = len(set(IN_FUNCTIONS))
    assert n <= MAX_FUNCTION_LEVEL, (
        f"{n} function-level imports of loadcam modules (at most {MAX_FUNCTION_LEVEL}): import "
        "at the top; inside a function only for optional heavy dependencies"
    )
