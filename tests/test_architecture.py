"""The layering of docs/architecture.md, read from the source with ``ast``: every import
(at the top of a module or inside a function) counts.

- no import cycle between skincli's modules;
- the core (model, sampling, posing, skinning, and what they stand on) imports no
  rendering, format, pipeline, command-line or click code;
- nothing under ``skincli/batch`` imports click or the command modules;
- no module is much longer than a screenful of screens (700 lines).
"""

from __future__ import annotations

import ast
from pathlib import Path

from tests.conftest import ROOT

PACKAGE = ROOT / "skincli"
CORE = ("skincli.model", "skincli.quat", "skincli.libm", "skincli.products", "skincli.kernels",
        "skincli.sample", "skincli.pose", "skincli.skinning", "skincli.errors", "skincli.cache",
        "skincli.files", "skincli.validate", "skincli.progress", "skincli.rig", "skincli.frames",
        "skincli.timeline", "skincli.deferred")
ABOVE_CORE = ("skincli.render", "skincli.formats", "skincli.commands", "skincli.cli", "skincli.run",
              "skincli.batch", "skincli.views", "skincli.requests", "skincli.export", "skincli.write",
              "skincli.parallel", "click")
MAX_LINES = 700


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Every module ``path`` imports, absolute, wherever the import statement is."""
    tree = ast.parse(path.read_text(), str(path))
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return found


def skincli_modules() -> dict[str, Path]:
    return {module_name(p): p for p in PACKAGE.rglob("*.py")}


def graph() -> dict[str, set[str]]:
    """module -> the skincli modules it imports (a name imported from a package that is a
    submodule counts as that submodule, else as the package)."""
    modules = skincli_modules()
    edges = {}
    for name, path in modules.items():
        targets = set()
        for imported in imports_of(path):
            while imported and imported not in modules:
                imported = imported.rpartition(".")[0]
            if imported and imported != name:
                targets.add(imported)
        edges[name] = targets
    return edges


def within(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def test_no_import_cycles():
    edges = graph()
    # Packages import their own submodules (their __init__ gathers them); a cycle through
    # a package's __init__ and its own child is that, not a layering cycle.
    state, stack, cycles = {}, [], []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for target in sorted(edges[node]):
            if target.startswith(node + "."):
                continue
            if state.get(target) == "open":
                cycles.append(stack[stack.index(target):] + [target])
            elif target not in state:
                visit(target)
        stack.pop()
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node)
    assert cycles == []


def test_the_core_imports_nothing_above_it():
    for name, path in skincli_modules().items():
        if within(name, CORE):
            above = {m for m in imports_of(path) if within(m, ABOVE_CORE)}
            assert above == set(), f"{name} imports {sorted(above)}"


def test_batch_knows_neither_click_nor_the_commands():
    for name, path in skincli_modules().items():
        if within(name, ("skincli.batch",)):
            bad = {m for m in imports_of(path) if within(m, ("click", "skincli.commands", "skincli.cli"))}
            assert bad == set(), f"{name} imports {sorted(bad)}"


def test_no_module_is_too_long():
    long = {name: n for name, path in skincli_modules().items()
            if (n := len(path.read_text().splitlines())) > MAX_LINES}
    assert long == {}
