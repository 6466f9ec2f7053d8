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
KNOWN_CYCLES = {
    ("hulls.mesh", "hulls.preflight"),  # mesh imports preflight inside load_hull (issue #12)
    ("pipelines.cmd_added_mass", "pipelines.cmd_export", "pipelines.simulators"),  # inside functions (issue #15)
}
KNOWN_PRIVATE = {
    ("pipelines.simulators", "pipelines.export", "_write_netcdf_atomic"),  # issue #15
}


def _canonical(cycle: list[str]) -> tuple[str, ...]:
    """A cycle a -> b -> ... -> a as the tuple of its distinct modules, rotated to start at the smallest."""
    ring = cycle[:-1]
    k = ring.index(min(ring))
    return tuple(ring[k:] + ring[:k])


def test_the_walk_sees_every_package():
    for pkg in PACKAGES:
        assert pkg in MODULES and sum(m.startswith(pkg + ".") for m in MODULES) >= 3


def test_no_import_cycles():
    edges = {m: sorted({t for t, _, _ in GRAPH[m] if t in MODULES and t != m}) for m in MODULES}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in edges[m]:
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in MODULES:
        if m not in state:
            visit(m)
    # a package's __init__ re-exports its modules: an edge into "bem" from "bem.x" would be a cycle too
    found = {_canonical(c) for c in cycles}
    new = found - KNOWN_CYCLES
    assert not new, "import cycles: " + "; ".join(" -> ".join(c + (c[0],)) for c in sorted(new))
    assert KNOWN_CYCLES <= found, f"fixed, remove from KNOWN_CYCLES: {sorted(KNOWN_CYCLES - found)}"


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
