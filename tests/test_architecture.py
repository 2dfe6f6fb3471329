"""The house plan of docs/architecture.md, checked on the source itself.

Every ``import`` statement of ``fp_flight`` and ``emulator`` is read from the syntax tree,
including the ones inside functions (lazy imports), so a cycle dodged by importing late
still counts. Imports under ``if TYPE_CHECKING:`` are left out: they never run (they
name a type for the annotations only). ``python tests/test_architecture.py`` prints the
import graph's cycles, the rule breaks and the largest source files.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fp_flight", "emulator")
MAX_LINES = 500
HARNESS = "emulator.harness"


def _modules() -> dict[str, Path]:
    """Dotted module name -> file, for every source file of the two packages."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _imported(node: ast.AST, module: str, is_package: bool, known: set[str]) -> list[str]:
    """The project modules an import statement loads (the most specific known module)."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom):
        if node.level:
            base = module.split(".")
            base = base[: len(base) - node.level + (1 if is_package else 0)]
            prefix = ".".join(base + ([node.module] if node.module else []))
        else:
            prefix = node.module or ""
        names = [f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in known else prefix
                 for a in node.names]
    else:
        return []
    out = []
    for name in names:
        while name and name not in known:
            name = name.rpartition(".")[0]
        if name:
            out.append(name)
    return out


def _runtime_nodes(tree: ast.AST):
    """Every node of ``tree`` except those under ``if TYPE_CHECKING:``."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                todo.extend(child.orelse)
            else:
                todo.append(child)


def import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports anywhere in its source."""
    mods = _modules()
    known = set(mods)
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        deps: set[str] = set()
        for node in _runtime_nodes(tree):
            deps.update(_imported(node, name, path.name == "__init__.py", known))
        deps.discard(name)
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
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

    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def rule_breaks(graph: dict[str, set[str]]) -> list[str]:
    """``fp_flight`` never imports ``emulator``; in ``emulator`` only the harness imports
    ``fp_flight``."""
    bad = []
    for mod, deps in sorted(graph.items()):
        for dep in sorted(deps):
            top, dep_top = mod.split(".")[0], dep.split(".")[0]
            if top == "fp_flight" and dep_top == "emulator":
                bad.append(f"{mod} imports {dep}")
            if (top == "emulator" and dep_top == "fp_flight"
                    and not (mod == HARNESS or mod.startswith(HARNESS + "."))):
                bad.append(f"{mod} imports {dep} (only {HARNESS} may)")
    return bad


def largest_files(n: int = 10) -> list[tuple[int, str]]:
    """The ``n`` longest source files (lines, path relative to the checkout)."""
    sizes = [(len(p.read_text(encoding="utf-8").splitlines()), str(p.relative_to(ROOT)))
             for p in _modules().values()]
    return sorted(sizes, reverse=True)[:n]


def test_cycle_finder_sees_a_lazy_cycle(tmp_path):
    """The checker itself: a cycle closed by an import inside a function is found."""
    a = ast.parse("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import pkg.c\n"
                  "def f():\n    from pkg import b\n")
    deps = set()
    for node in _runtime_nodes(a):
        deps.update(_imported(node, "pkg.a", False, {"pkg", "pkg.a", "pkg.b"}))
    assert deps == {"pkg.b"}
    assert cycles({"pkg.a": {"pkg.b"}, "pkg.b": {"pkg.a"}, "pkg.c": {"pkg.a"}}) == [
        ["pkg.a", "pkg.b"]]


def test_no_import_cycles():
    found = cycles(import_graph())
    assert not found, "import cycles (lazy imports included):\n" + "\n".join(
        " <-> ".join(c) for c in found)


def test_dependency_rule():
    bad = rule_breaks(import_graph())
    assert not bad, "\n".join(bad)


def test_no_source_file_over_the_limit():
    big = [(n, p) for n, p in largest_files(len(_modules())) if n > MAX_LINES]
    assert not big, f"source files over {MAX_LINES} lines: {big}"


if __name__ == "__main__":
    g = import_graph()
    print(f"{len(g)} modules, {sum(map(len, g.values()))} import edges")
    for c in cycles(g):
        print("cycle:", " <-> ".join(c))
    for b in rule_breaks(g):
        print("rule:", b)
    print("largest source files:")
    for n, p in largest_files():
        print(f"  {n:5d}  {p}")
