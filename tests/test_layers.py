"""The package layers (docs/ARCHITECTURE.md "Layers"): imports point one way, form no cycle, never hide inside a
function, and every module imports in a fresh interpreter; report.py reads runs without torch or the algorithms."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

LAYERS = {"dectl": 0, "envs": 1, "algorithms": 2, "runtime": 3, "experiments": 4}


def modules() -> dict[str, Path]:
    """Every module of the project's packages and scripts, by dotted name."""
    out = {}
    for package in LAYERS:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def imports(path: Path, known: dict[str, Path]) -> list[tuple[str, int, bool]]:
    """(imported project module, line, at module level) for every import statement of ``path``."""
    tree = ast.parse(path.read_text())
    top_level = {id(node) for node in tree.body} | {
        id(child) for node in tree.body if isinstance(node, ast.If) for child in ast.walk(node)}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            # ``from a import b`` imports module a.b when that is a module, else a name of a
            names = [f"{node.module}.{alias.name}" if f"{node.module}.{alias.name}" in known else node.module
                     for alias in node.names]
        else:
            continue
        for name in names:
            if name.split(".")[0] in LAYERS and name in known:
                found.append((name, node.lineno, id(node) in top_level))
    return found


def graph() -> dict[str, set[str]]:
    known = modules()
    return {name: {target for target, _, _ in imports(path, known)} for name, path in known.items()}


def test_imports_point_down_the_layers():
    wrong = [f"{src} imports {dst}" for src, targets in graph().items() for dst in targets
             if LAYERS[dst.split(".")[0]] > LAYERS[src.split(".")[0]]]
    assert wrong == []


def test_no_project_import_hides_inside_a_function():
    known = modules()
    hidden = [f"{path.relative_to(ROOT)}:{line} imports {name}" for path in known.values()
              for name, line, top in imports(path, known) if not top]
    assert hidden == []


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """A cycle of the directed graph as a list of nodes, or None."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        state[node] = "done"
        stack.pop()
        return None

    for node in sorted(edges):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_the_cycle_check_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_the_import_graph_has_no_cycle():
    assert find_cycle(graph()) is None


def dependency_order(edges: dict[str, set[str]]) -> list[str]:
    order, seen = [], set()

    def visit(node):
        if node in seen:
            return
        seen.add(node)
        for nxt in sorted(edges[node]):
            visit(nxt)
        order.append(node)

    for node in sorted(edges):
        visit(node)
    return order


@pytest.mark.slow
def test_every_module_imports_in_a_fresh_interpreter_in_dependency_order():
    order = [m for m in dependency_order(graph()) if not m.startswith("experiments")]
    script = ("import importlib, json, sys\nfailed = {}\n"
              f"for name in {order!r}:\n"
              "    try:\n        importlib.import_module(name)\n"
              "    except Exception as err:\n        failed[name] = repr(err)\n"
              "print(json.dumps(failed))\n")
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == {}


def test_report_reads_runs_without_torch_or_the_algorithms():
    script = (f"import sys\nsys.path.insert(0, {str(ROOT / 'experiments')!r})\nimport report\n"
              "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'torchrl', 'tensordict', 'algorithms',"
              " 'envs', 'runtime'}))\n")
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
