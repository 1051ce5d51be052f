"""The package map: which package may import which, no import cycles (function-level
imports included), and no library module importing the command line."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("cases", "sph", "grid", "runner", "bench", "interop", "compare")
#: Every package and the packages it may import (besides itself and third-party code).
ALLOWED = {
    "cases": set(),
    "sph": {"cases"},
    "grid": {"cases"},
    "runner": {"cases"},
    "bench": {"cases", "sph", "grid", "runner"},
    "interop": {"cases", "sph", "grid"},
    "compare": {"cases", "runner", "sph", "bench", "interop"},
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Every sphgrid module ``path`` imports, at any depth of the file."""
    tree = ast.parse(path.read_text())
    pkg = _module_name(path).split(".")
    if path.name != "__init__.py":
        pkg = pkg[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
                if node.module is not None:
                    out.add(mod)
                out.update(f"{mod}.{a.name}" for a in node.names)
            else:
                out.add(node.module)
                out.update(f"{node.module}.{a.name}" for a in node.names)
    return {m for m in out if m.split(".")[0] in PACKAGES}


def _graph() -> dict[str, set[str]]:
    files = [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")]
    names = {_module_name(p) for p in files}
    graph = {}
    for p in files:
        deps = set()
        for m in _imports(p):
            while m not in names and "." in m:  # 'pkg.mod.attr' -> 'pkg.mod'
                m = m.rsplit(".", 1)[0]
            if m in names and m != _module_name(p):
                deps.add(m)
        graph[_module_name(p)] = deps
    return graph


def test_packages_import_only_what_the_layout_allows():
    bad = []
    for mod, deps in _graph().items():
        top = mod.split(".")[0]
        for d in deps:
            other = d.split(".")[0]
            if other != top and other not in ALLOWED[top]:
                bad.append(f"{mod} -> {d}")
    assert not bad, bad


def test_the_compare_side_reaches_solvers_only_through_the_registry_or_named_physics():
    """compare imports no solver module but the SPH softening kernels the Fig. 1 scene
    draws; bench imports solver internals, as benchmarks of them must."""
    uses = {(m, d) for m, deps in _graph().items() if m.startswith("compare")
            for d in deps if d.split(".")[0] in ("sph", "grid")}
    assert uses == {("compare.scene_fig1", "sph.softening")}, uses


def test_no_import_cycles_between_modules():
    graph = _graph()
    state: dict[str, int] = {}
    cycle: list[str] = []

    def visit(m, stack):
        state[m] = 1
        for d in graph.get(m, ()):
            if state.get(d) == 1:
                cycle.extend(stack[stack.index(d):] + [d])
                return True
            if state.get(d) is None and visit(d, stack + [d]):
                return True
        state[m] = 2
        return False

    for m in graph:
        if state.get(m) is None and visit(m, [m]):
            break
    assert not cycle, " -> ".join(cycle)


def test_no_library_module_imports_the_command_line():
    offenders = [m for m, deps in _graph().items() if "compare.cli" in deps]
    assert not offenders, offenders
