"""The package's layers: imports only go down, no import circle, libsumo / traci only in `sumo/`.

Reads every module's source (module-level and function-level imports alike); runs nothing.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE_DIR = Path(__file__).resolve().parent.parent / "portsim"
# rank of each layer: a module may import its own subpackage and lower ranks only; equal ranks
# (config / network, paper / sumo) are siblings that must not know each other
LAYER_RANK = {"util": 0, "core": 1, "config": 2, "network": 2, "paper": 3, "sumo": 3, "cosim": 4, "terminal": 5, "sweep": 6, "cli": 7}
TOP_LEVEL_MODULES = {"portsim", "portsim.__main__"}  # the package itself and `python -m portsim`
SUMO_BINDINGS = {"libsumo", "traci"}


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE_DIR.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path) -> set[str]:
    """Absolute names of every module this file imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = package.split(".")
                base = ".".join(pkg[: len(pkg) - node.level + 1] + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)  # `from pkg import module`
    return out


MODULES = {module_name(p): p for p in sorted(PACKAGE_DIR.rglob("*.py"))}


def portsim_imports(name: str) -> set[str]:
    return {m for m in imports_of(MODULES[name]) if m in MODULES and m != name}


def layer_of(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYER_RANK else None


def test_every_module_is_in_a_layer():
    stray = [m for m in MODULES if m not in TOP_LEVEL_MODULES and layer_of(m) is None]
    assert stray == []


def test_every_layer_says_what_it_owns_and_may_import():
    for layer in LAYER_RANK:
        doc = ast.get_docstring(ast.parse((PACKAGE_DIR / layer / "__init__.py").read_text())) or ""
        assert "Owns" in doc and "May import" in doc, layer


@pytest.mark.parametrize("name", sorted(m for m in MODULES if layer_of(m)))
def test_imports_only_go_down(name):
    own = layer_of(name)
    for target in portsim_imports(name):
        other = layer_of(target)
        if other is None or other == own:
            continue
        assert LAYER_RANK[other] < LAYER_RANK[own], f"{name} ({own}) imports {target} ({other})"


def test_libsumo_and_traci_only_in_the_sumo_layer():
    offenders = sorted(name for name, path in MODULES.items() if layer_of(name) != "sumo"
                       and {m.split(".")[0] for m in imports_of(path)} & SUMO_BINDINGS)
    assert offenders == []


def test_no_import_circle():
    graph = {m: portsim_imports(m) - {"portsim"} for m in MODULES}
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m: str):
        state[m] = 1
        path.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                raise AssertionError("import circle: " + " -> ".join(path[path.index(t):] + [t]))
            if t not in state:
                visit(t)
        path.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
