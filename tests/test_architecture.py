"""The architecture as checks: the layers of docs/design.md section 2 (import-linter), no import
cycle between sub-packages, and no capability guessed with getattr/hasattr outside core/."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

from tests.conftest import ROOT

PACKAGE = ROOT / "coopgrasp"
#: a getattr/hasattr outside core/ must say why on its line: it reads no backend or component
ALLOWED = "# getattr-ok:"


def test_the_layer_contracts_hold() -> None:
    exe = shutil.which("lint-imports") or str(Path(sys.executable).parent / "lint-imports")
    done = subprocess.run([exe], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


def _imports() -> dict[str, set[str]]:
    """Sub-package -> the sub-packages it imports (every import, function-level ones too)."""
    edges: dict[str, set[str]] = defaultdict(set)
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).parts
        sub = rel[0].removesuffix(".py")
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            for name in names:
                parts = name.split(".")
                if parts[0] == "coopgrasp" and len(parts) > 1 and parts[1] != sub:
                    edges[sub].add(parts[1])
    return edges


def test_no_import_cycle_between_sub_packages() -> None:
    edges = _imports()
    cycles = []

    def visit(node: str, stack: list[str]) -> None:
        for nxt in sorted(edges.get(node, ())):
            if nxt in stack:
                cycles.append(" -> ".join([*stack[stack.index(nxt) :], nxt]))
            elif len(stack) < 12:
                visit(nxt, [*stack, nxt])

    for start in sorted(edges):
        visit(start, [start])
    assert not cycles, sorted(set(cycles))


def test_no_getattr_or_hasattr_outside_core() -> None:
    found = []
    for path in PACKAGE.rglob("*.py"):
        if path.relative_to(PACKAGE).parts[0] == "core":
            continue
        lines = path.read_text().splitlines()
        for node in ast.walk(ast.parse("\n".join(lines))):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id in ("getattr", "hasattr")
                and ALLOWED not in lines[node.lineno - 1]
            ):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {lines[node.lineno - 1]}")
    assert not found, "\n".join(found)


@pytest.mark.parametrize("kind", ["backend", "sensor", "controller", "motion", "trajectory"])
def test_every_builtin_satisfies_its_protocol(kind, registries) -> None:
    """Each built-in class has every member of its kind's Protocol (a class-level check; the
    registry checks every product again when a pipeline is built)."""
    import importlib

    from coopgrasp.core.protocols import protocol_members

    registry = registries.kind(kind)
    for entry in registry:
        module, _, attr = str(entry.factory).partition(":")
        cls = getattr(importlib.import_module(module), attr)  # getattr-ok: a test
        methods = [
            m
            for m in protocol_members(registry.protocol)
            if callable(getattr(registry.protocol, m, None))
        ]  # getattr-ok: a test
        missing = [m for m in methods if not callable(getattr(cls, m, None))]  # getattr-ok
        assert not missing, f"{entry.tag}: {missing}"


def test_no_function_over_60_lines_in_the_loop_control_and_recording() -> None:
    """Each piece reads top to bottom: no function over 60 lines in pipeline/, control/,
    recording/ (split by job instead)."""
    long = []
    for sub in ("pipeline", "control", "recording"):
        for path in sorted((PACKAGE / sub).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    lines = node.end_lineno - node.lineno + 1
                    if lines > 60:
                        long.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.name} {lines}")
    assert not long, "\n".join(long)
