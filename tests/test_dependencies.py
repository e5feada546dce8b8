"""Dependencies flow one way: app -> sims, controller; sims -> controller; controller: neither."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

FORBIDDEN = {
    "sloshless.controller": ("sloshless.app", "sloshless.sims", "fastapi", "pybullet", "viser",
                             "uvicorn"),
    "sloshless.sims": ("sloshless.app", "fastapi", "viser", "uvicorn"),
}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_does_not_import_upstream(package: str) -> None:
    code = (
        "import importlib, pkgutil, sys\n"
        f"pkg = importlib.import_module('{package}')\n"
        "for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
        "    importlib.import_module(m.name)\n"
        f"bad = [m for m in sys.modules if any(m == f or m.startswith(f + '.') "
        f"for f in {FORBIDDEN[package]!r})]\n"
        "print(','.join(sorted(bad)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{package} imports {out.stdout.strip()}"


def _module_imports(root: Path) -> dict[str, set[str]]:
    """Each module of app, controller and sims -> the project modules it imports anywhere in it
    (functions included: an import moved into a function still closes a circle), except under
    ``if TYPE_CHECKING:`` (annotations only)."""
    mods = {}
    for pkg in ("app", "controller", "sims"):
        for f in (root / pkg).rglob("*.py"):
            parts = f.relative_to(root).with_suffix("").parts
            name = "sloshless." + ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            mods[name] = f
    graph: dict[str, set[str]] = {}
    for name, f in mods.items():
        tree = ast.parse(f.read_text())
        skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                and getattr(node.test, "id", None) == "TYPE_CHECKING"
                for n in ast.walk(node)}
        out = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names if a.name in mods)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    out.add(sub if sub in mods else node.module)
        graph[name] = {m for m in out if m in mods and m != name}
    return graph


def test_no_import_circle() -> None:
    """No module imports itself through others (the design's one-way dependencies, within the
    packages too): every cycle of the import graph is named."""
    graph = _module_imports(Path(__file__).resolve().parents[1])
    done: set[str] = set()
    cycles: list[str] = []

    def visit(n: str, path: list[str]) -> None:
        if n in path:
            cycles.append(" -> ".join([*path[path.index(n):], n]))
            return
        if n in done:
            return
        for m in sorted(graph[n]):
            visit(m, [*path, n])
        done.add(n)

    for n in sorted(graph):
        visit(n, [])
    assert not cycles, "import circles:\n" + "\n".join(cycles)
