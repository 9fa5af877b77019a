"""The capslight import graph (every module's imports, function-level ones included) has no circle, the lower
layers never import the higher ones, and the layers below the config's Hydra side never load Hydra or OmegaConf."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "capslight"

# Lower layers (first name after ``capslight.``); extend the lists when a package is added.
LOWER = {"config", "geometry", "image", "descriptor_layout", "keypoints", "models", "losses", "data"}
HIGHER = {"features", "benchmarks", "training", "perf"}
# Layers that take plain dataclasses and never load Hydra or OmegaConf (only capslight.config.store imports them,
# and capslight.config loads it on first use of its names).
HYDRA_FREE = {"models", "losses", "geometry", "image", "descriptor_layout", "keypoints"}
HYDRA = {"hydra", "omegaconf"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_nodes(tree: ast.AST, at_import: bool):
    """The import statements of a module: all of them, or (``at_import``) those that run when it is imported (not
    inside a function body)."""
    if not at_import:
        yield from (n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom))
        return
    todo = list(ast.iter_child_nodes(tree))
    while todo:
        node = todo.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            todo.extend(ast.iter_child_nodes(node))


def _external(path: Path, at_import: bool = False) -> set[str]:
    """The top-level names of the packages outside capslight that a module imports."""
    out = set()
    for node in _import_nodes(ast.parse(path.read_text(), str(path)), at_import):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [] if node.level else [node.module or ""]
        out |= {n.split(".")[0] for n in names if n.split(".")[0] != "capslight"}
    return out


def _graph(at_import: bool = False) -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in SRC.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps = set()
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in _import_nodes(ast.parse(path.read_text(), str(path)), at_import):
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


def test_lower_layers_import_neither_hydra_nor_omegaconf():
    """Statically: no module of the HYDRA_FREE layers imports Hydra or OmegaConf (function-level imports included),
    and none loads a capslight module that does when imported (following what runs at import time, the packages
    above each module included: importing ``capslight.config.schema`` runs ``capslight/config/__init__.py``)."""
    modules = {_module_name(p): p for p in SRC.rglob("*.py")}
    free = sorted(m for m in modules if _top(m) in HYDRA_FREE)
    direct = [f"{m} imports {sorted(_external(modules[m]) & HYDRA)}" for m in free if _external(modules[m]) & HYDRA]
    assert not direct, "\n".join(direct)
    graph = _graph(at_import=True)
    loads = {m for m, p in modules.items() if _external(p, at_import=True) & HYDRA}
    assert "capslight.config.store" in loads  # the one place that imports Hydra (the check sees it)
    bad = []
    for start in free:
        seen, todo, via = {start}, [start], {start: start}
        while todo:
            m = todo.pop()
            parents = [".".join(m.split(".")[:i]) for i in range(1, len(m.split(".")))]
            for d in [*graph.get(m, ()), *parents]:
                if d in modules and d not in seen:
                    seen.add(d)
                    via[d] = m
                    todo.append(d)
        for m in sorted(seen & loads):
            chain = [m]
            while chain[-1] != start:
                chain.append(via[chain[-1]])
            bad.append(" <- ".join(chain))
    assert not bad, "these load Hydra/OmegaConf when imported:\n" + "\n".join(bad)


def test_models_and_losses_load_neither_hydra_nor_omegaconf():
    """At run time, in a fresh interpreter: importing the models, the losses and the layers below them (and the
    config's schema, checks and reference switches) leaves Hydra and OmegaConf unloaded."""
    code = ("import sys, capslight.models, capslight.losses, capslight.geometry, capslight.image, "
            "capslight.descriptor_layout, capslight.keypoints, capslight.config; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('hydra', 'omegaconf'))); "
            "assert 'hydra' not in sys.modules and 'omegaconf' not in sys.modules")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, f"importing capslight.models / capslight.losses loads {run.stdout.strip()}" \
                                f"\n{run.stderr[-2000:]}"
