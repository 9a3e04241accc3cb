"""The packages import only downwards, and no module takes part in an import circle.

Every import in ``quadgs/`` is read from the source (module level and inside functions alike:
a deferred import is still a dependency). A package that is not in LAYERS fails the test, so
a new package has to say where it sits.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "quadgs"

# Lower numbers are lower layers; a package may import any lower layer, and its own modules
# at the same or a lower layer. The longest matching name gives a module's layer, so a module
# can sit above (or below) the rest of its package.
LAYERS: dict[str, int] = {
    "quadgs.errors": 0,
    "quadgs.protocol": 1,
    "quadgs.simulator": 2,
    "quadgs.importers": 3,
    "quadgs.reproduce": 4,
    # The analyzer's candidate machinery: what an effect module builds its candidates and its
    # analysis from (the Candidate base and shared columns, the analysis types, the flight, its
    # residual bases, the experiments a tie names, and the channels' fixed least-squares steps
    # a candidate can weigh its own information with). Below quadgs.effects, which imports it.
    "quadgs.analyzer.errors": 4,
    "quadgs.analyzer.limits": 4,
    "quadgs.analyzer.flight": 4,
    "quadgs.analyzer.model": 4,
    "quadgs.analyzer.fit": 4,
    "quadgs.analyzer.effects": 4,
    "quadgs.analyzer.effect_analysis": 4,
    "quadgs.analyzer.scenarios": 4,
    "quadgs.analyzer.experiments": 4,
    # One module per effect: the simulator's definition and the analyzer's candidates and
    # analysis together, so above both halves' base types.
    "quadgs.effects": 5,
    # Turns an analysis's findings into effects by id: it reads the registry.
    "quadgs.simulator.calibration": 6,
    # The rest of the analyzer works on the whole set of effects (the library, selection, the
    # docs page) or on the calibrated twin (the closed-loop replay).
    "quadgs.analyzer": 7,
    "quadgs.runner": 8,
    "quadgs.groundstation": 9,
    "quadgs.mavlink": 10,
    # The dashboard's assembly: vehicle, link, station, page and the MAVLink endpoint beside it.
    "quadgs.groundstation.session": 11,
    "quadgs.cli": 12,
    "quadgs.__main__": 13,
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return {name for name in found if name == "quadgs" or name.startswith("quadgs.")}


def _graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in ROOT.rglob("*.py")}
    return {
        name: {imp for imp in _imports(path) if imp in modules and imp != name}
        for name, path in modules.items()
    }


def _package(module: str) -> str:
    best = max(
        (p for p in LAYERS if module == p or module.startswith(p + ".")), key=len, default=""
    )
    return best


def _top(name: str) -> str:
    return ".".join(name.split(".")[:2])


def test_every_package_has_a_layer():
    unknown = sorted({m for m in _graph() if m != "quadgs" and not _package(m)})
    assert not unknown, f"add these to LAYERS in {Path(__file__).name}: {unknown}"


def test_no_package_imports_upwards_or_sideways():
    bad = []
    for module, deps in _graph().items():
        here = _package(module)
        if not here:
            continue
        for dep in deps:
            there = _package(dep)
            if not there or there == here:
                continue
            same_package = _top(there) == _top(here)
            if LAYERS[there] > LAYERS[here] or (LAYERS[there] == LAYERS[here] and not same_package):
                bad.append(f"{module} imports {dep}")
    assert not bad, "\n".join(sorted(bad))


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                return [*stack[stack.index(dep) :], dep]
            if dep not in state and (cycle := visit(dep)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_no_import_circle():
    # A package's __init__ importing its own modules is how a package exposes them, not a circle.
    graph = {
        m: {
            d
            for d in deps
            if not (ROOT / Path(*m.split(".")[1:]) / "__init__.py").exists()
            or not d.startswith(m + ".")
        }
        for m, deps in _graph().items()
    }
    cycle = _find_cycle(graph)
    assert cycle is None, " -> ".join(cycle)


@pytest.mark.parametrize(
    ("graph", "expected"),
    [
        ({"a": {"b"}, "b": {"a"}}, ["a", "b", "a"]),
        ({"a": {"b"}, "b": {"c"}, "c": set()}, None),
    ],
)
def test_the_circle_finder_finds_circles(graph, expected):
    assert _find_cycle(graph) == expected
