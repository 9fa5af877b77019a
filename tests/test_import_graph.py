"""The capslight import graph (every module's imports, function-level ones included) has no circle, and the lower
layers never import the higher ones."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "capslight"

# Lower layers (first name after ``capslight.``); extend the lists when a package is added.
LOWER = {"geometry", "image", "descriptor_layout", "keypoints", "models", "losses", "data"}
HIGHER = {"features", "benchmarks", "training", "perf"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in SRC.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps = set()
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    base = ".".join(up + ([base] if base else []))
                # ``from capslight.x import y`` may import the submodule y
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in modules:  # a name inside a module: the module
                    t = t.rpartition(".")[0]
                if t and t != name:
                    deps.add(t)
        graph[name] = deps
    return graph


def _top(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_graph_covers_the_package():
    g = _graph()
    assert "capslight.features.caps" in g and "capslight.benchmarks.cli" in g and "capslight.image" in g


def test_no_upward_import():
    bad = [f"{m} -> {d}" for m, deps in _graph().items() if _top(m) in LOWER for d in deps if _top(d) in HIGHER]
    assert not bad, "lower layers import higher ones:\n" + "\n".join(sorted(bad))


def test_import_graph_is_acyclic():
    g = _graph()
    # Package __init__ files re-export their submodules; an edge from a package to its own submodule is no cycle.
    edges = {m: {d for d in deps if not d.startswith(m + ".")} for m, deps in g.items()}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(edges.get(m, ())):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_config_and_descriptor_layout_load_without_torch():
    """``capslight.config`` (composed by every CLI before anything heavy) and the descriptor layout it checks
    against stay torch-free at import; a fresh interpreter, so that no other test's imports count."""
    code = ("import sys, capslight.config, capslight.descriptor_layout; "
            "print(sorted(m for m in ('torch', 'kornia', 'cv2') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", f"importing capslight.config loads {out.strip()}"
