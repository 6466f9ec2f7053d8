"""The import graph of the packages: no cycles, no private names across modules, layers point one way.

Walks every module of bem, hulls, kirchhoff and pipelines with ``ast`` (imports
anywhere in a module, including inside functions, count: a cycle hidden in a
function is still a cycle). DESIGN.md: pipelines -> bem -> hulls -> kirchhoff.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("kirchhoff", "hulls", "bem", "pipelines")
#: What each package may import from the others.
ALLOWED = {
    "kirchhoff": set(),
    "hulls": {"kirchhoff"},
    "bem": {"kirchhoff", "hulls"},
    "pipelines": {"kirchhoff", "hulls", "bem"},
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1]) if parts[-1] == "__init__" else ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).glob("*.py"))}


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[str, list[str], int]]:
    """(imported module, names taken from it, line) for every project import of the module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in PACKAGES:
                    out.append((alias.name, [], node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] not in PACKAGES:
                continue
            names = [a.name for a in node.names]
            submodules = [f"{target}.{n}" for n in names if f"{target}.{n}" in MODULES]
            if submodules:  # "from bem import kernels": the module is the import
                out += [(m, [], node.lineno) for m in submodules]
                names = [n for n in names if f"{target}.{n}" not in MODULES]
                if not names:
                    continue
            out.append((target, names, node.lineno))
    return out


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}

#: Known debts, to be removed by the modules' owners; the tests fail on any NEW cycle or private import,
#: and on an entry here that no longer occurs (so the lists only shrink).
KNOWN_CYCLES = []
KNOWN_PRIVATE = set()


def test_the_walk_sees_every_package():
    for pkg in PACKAGES:
        assert pkg in MODULES and sum(m.startswith(pkg + ".") for m in MODULES) >= 3


def _strongly_connected(edges: dict[str, list[str]]) -> list[set[str]]:
    """Tarjan's strongly connected components of the import graph (a component of >1 module is a cycle)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[set[str]] = []

    def visit(m):
        index[m] = low[m] = len(index)
        stack.append(m)
        on.add(m)
        for t in edges[m]:
            if t not in index:
                visit(t)
                low[m] = min(low[m], low[t])
            elif t in on:
                low[m] = min(low[m], index[t])
        if low[m] == index[m]:
            comp = set()
            while True:
                t = stack.pop()
                on.discard(t)
                comp.add(t)
                if t == m:
                    break
            out.append(comp)

    for m in edges:
        if m not in index:
            visit(m)
    return out


def test_no_import_cycles():
    # imports inside functions count: a cycle they hide is still a cycle
    edges = {m: sorted({t for t, _, _ in GRAPH[m] if t in MODULES and t != m}) for m in MODULES}
    cycles = [c for c in _strongly_connected(edges) if len(c) > 1]
    new = [sorted(c) for c in cycles if not any(c <= known for known in KNOWN_CYCLES)]
    assert not new, f"import cycles among: {new}"
    fixed = [sorted(k) for k in KNOWN_CYCLES if not any(c & k for c in cycles)]
    assert not fixed, f"fixed, remove from KNOWN_CYCLES: {fixed}"


def test_no_private_names_imported_across_modules():
    found = {(m, t, n) for m, imports in GRAPH.items() for t, names, _ in imports
             for n in names if n.startswith("_") and t != m}
    new = found - KNOWN_PRIVATE
    assert not new, "private names imported across modules:\n" + "\n".join(f"{m} takes {n!r} from {t}"
                                                                          for m, t, n in sorted(new))
    assert KNOWN_PRIVATE <= found, f"fixed, remove from KNOWN_PRIVATE: {sorted(KNOWN_PRIVATE - found)}"


@pytest.mark.parametrize("package", PACKAGES)
def test_layers_point_one_way(package):
    bad = [f"{m}:{line} imports {t}" for m, imports in GRAPH.items() if m.split(".")[0] == package
           for t, _, line in imports if t.split(".")[0] not in ALLOWED[package] | {package}]
    assert not bad, f"{package} may import only {sorted(ALLOWED[package])}:\n" + "\n".join(bad)
