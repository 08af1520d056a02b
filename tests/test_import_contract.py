"""The import contract of DESIGN.md section 2 (issue 19, point 3): imports run down the
layers, never up, and no two modules import each other, directly or round a loop.

The graph is read from the source with `ast`, not by importing it, so that it holds every
import: module-level ones, function-local ones (which hide a cycle from Python, not from a
reader), relative ones, and the "semnav.pkg.module[:name]" strings of the registries that
`importlib.import_module` loads (experiments.methods.METHODS, bench.BENCHES, cli.COMMAND_MODULES).

Layers, bottom to top (DESIGN.md section 2):

    foundation (semnav, errors, vocabulary, artifacts, cliutil) -> world -> sensors -> sim
    -> sim3d -> perception | maps -> policy -> nav -> experiments | io -> carla
    -> bench | demo -> cli

A module may import its own package, a lower layer, and, in the foundation, its
neighbours; packages that share a layer (perception and maps, experiments and io) are
independent of each other. `sim3d` is "beside sim": it drives sim's car model and
labeller in 3D, and sim never imports it. `cliutil` (argument types) is foundation: it
imports only the standard library, and every package's `commands.py` imports it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import semnav

SRC = Path(semnav.__file__).parent

LAYERS: tuple[tuple[str, ...], ...] = (
    ("semnav", "semnav.errors", "semnav.vocabulary", "semnav.artifacts", "semnav.cliutil"),
    ("semnav.world",),
    ("semnav.sensors",),
    ("semnav.sim",),
    ("semnav.sim3d",),
    ("semnav.perception", "semnav.maps"),
    ("semnav.policy",),
    ("semnav.nav",),
    ("semnav.experiments", "semnav.io"),
    ("semnav.carla",),
    ("semnav.bench", "semnav.demo"),  # `semnav bench` and `semnav demo`, which cli registers
    ("semnav.cli",),
)
FOUNDATION = 0

# Known violations, each an edge (importer module, imported module) with the issue that
# removes it. Nothing else may run up the layers; an entry whose import is gone fails
# `test_every_allowed_violation_still_exists`, so that the list only shrinks.
ALLOWED: dict[tuple[str, str], str] = {}

# Known loops between modules, each broken at one edge named here with the issue that
# removes it; a new loop fails `test_no_import_cycles_between_modules`.
ALLOWED_LOOP_EDGES: dict[tuple[str, str], str] = {}


def modules(root: Path = SRC) -> dict[str, tuple[Path, bool]]:
    """Every module under `root`: dotted name -> (file, is a package's __init__)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = ["semnav", *path.relative_to(root).with_suffix("").parts]
        is_package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return out


def _resolve(name: str, known: set[str]) -> str | None:
    """The module a dotted name lives in: itself, or its longest prefix that is a module."""
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def imports(name: str, is_package: bool, source: str, known: set[str]) -> list[tuple[str, int]]:
    """(imported semnav module, line) for every import in `source`, wherever it is written."""
    package = name.split(".") if is_package else name.split(".")[:-1]
    found: list[tuple[str, int]] = []
    for node in ast.walk(ast.parse(source)):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            # `from semnav.maps import plan` imports the module semnav.maps.plan.
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            text = node.value.split(":")[0]  # registries name "module:callable"
            if text.startswith("semnav.") and text in known:
                targets = [text]
        for target in targets:
            module = _resolve(target, known) if target.startswith("semnav") else None
            if module is not None and module != name:
                found.append((module, node.lineno))
    return found


def graph(root: Path = SRC) -> dict[str, dict[str, int]]:
    """importer -> {imported module: first line}."""
    mods = modules(root)
    known = set(mods)
    out: dict[str, dict[str, int]] = {}
    for name, (path, is_package) in mods.items():
        edges = out.setdefault(name, {})
        for target, line in imports(name, is_package, path.read_text(), known):
            edges.setdefault(target, line)
    return out


def component(module: str) -> str | None:
    """The layer entry a module belongs to: the longest entry of LAYERS that is it or its package."""
    best = None
    for layer in LAYERS:
        for entry in layer:
            if (module == entry or module.startswith(entry + ".")) and (best is None or len(entry) > len(best)):
                best = entry
    return best


def rank(entry: str) -> int:
    return next(i for i, layer in enumerate(LAYERS) if entry in layer)


def violations(edges: dict[str, dict[str, int]]) -> list[tuple[str, str, int, str]]:
    """(importer, imported, line, why) for every import that runs up or across the layers."""
    out = []
    for src, targets in sorted(edges.items()):
        a = component(src)
        for dst, line in sorted(targets.items()):
            b = component(dst)
            if a is None or b is None or a == b:
                continue
            ra, rb = rank(a), rank(b)
            if ra < rb:
                out.append((src, dst, line, f"up: {a} is below {b}"))
            elif ra == rb and ra != FOUNDATION:
                out.append((src, dst, line, f"across: {a} and {b} share a layer and are independent"))
    return out


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:  # recursion depth is bounded by the module count (~130)
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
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
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return sorted(found)


def _where(src: str, line: int) -> str:
    path, _ = modules()[src]
    return f"{path.relative_to(SRC.parent)}:{line}"


def test_every_module_has_a_layer():
    """A new top-level module or package must be placed in LAYERS before it is imported."""
    missing = [m for m in modules() if component(m) is None]
    assert not missing, f"modules in no layer of LAYERS (add them where DESIGN.md puts them): {missing}"


def test_no_import_runs_up_or_across_the_layers():
    found = [v for v in violations(graph()) if (v[0], v[1]) not in ALLOWED]
    assert not found, "imports against the layers of DESIGN.md section 2:\n" + "\n".join(
        f"  {_where(src, line)}: {src} imports {dst} ({why})" for src, dst, line, why in found)


def test_every_allowed_violation_still_exists():
    """The allow-list only shrinks: an entry whose import is gone must be deleted."""
    present = {(src, dst) for src, dst, _, _ in violations(graph())}
    stale = [edge for edge in ALLOWED if edge not in present]
    assert not stale, f"these imports are gone or no longer violate the layers; delete them from ALLOWED: {stale}"


def test_no_import_cycles_between_modules():
    """Function-local imports and registry strings included: a cycle they hide is still a cycle."""
    found = cycles({m: {t for t in targets if (m, t) not in ALLOWED_LOOP_EDGES} for m, targets in graph().items()})
    assert not found, f"import cycles between modules: {found}"


def test_every_allowed_loop_still_exists():
    edges = graph()
    stale = [(a, b) for a, b in ALLOWED_LOOP_EDGES if b not in edges.get(a, {})]
    assert not stale, f"these imports are gone; delete them from ALLOWED_LOOP_EDGES: {stale}"


def test_no_import_cycles_between_packages():
    """Over the layer entries (subpackages and foundation modules), without the allowed
    violations (each of those closes a loop by definition, and is listed above)."""
    packages: dict[str, set[str]] = {}
    for src, targets in graph().items():
        for dst in targets:
            a, b = component(src), component(dst)
            if a is not None and b is not None and a != b and (src, dst) not in ALLOWED:
                packages.setdefault(a, set()).add(b)
    found = cycles(packages)
    assert not found, f"import cycles between packages: {found}"


def test_the_walker_sees_hidden_relative_and_registry_imports():
    """The checker itself: a planted upward import is found wherever it hides."""
    known = set(modules())
    source = '''
from . import model
from ..sensors.scan import ScanSpec


def late():
    from semnav.nav.navigator import SemanticNavigator  # function-local, upward
    import semnav.experiments.judge  # plain import, upward


METHODS = {"semantic": "semnav.nav.navigator:default_navigator"}  # a registry string, upward
'''
    found = imports("semnav.world.planted", False, source, known)
    assert {m for m, _ in found} == {"semnav.world.model", "semnav.sensors.scan", "semnav.nav.navigator",
                                     "semnav.experiments.judge"}
    planted = {"semnav.world.planted": dict(found)}
    assert {(dst, why.split(":")[0]) for _, dst, _, why in violations(planted)} == {
        ("semnav.sensors.scan", "up"), ("semnav.nav.navigator", "up"), ("semnav.experiments.judge", "up")}
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert violations({"semnav.maps.x": {"semnav.perception.classifier": 1}})[0][3].startswith("across")
