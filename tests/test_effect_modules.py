"""One module per effect: quadgs/effects/ holds every id, and no engine code outside it
special-cases an id (a comparison, a dict key or an index by an effect id's literal)."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from quadgs import effects
from quadgs.analyzer.effect_analysis import Entry, RegistryError
from quadgs.effects import EFFECT_IDS, MODULES, TIE_ORDER, drag, mass
from quadgs.simulator.effects import EffectError, build_model

ROOT = Path(__file__).resolve().parents[1] / "quadgs"
EFFECTS_DIR = ROOT / "effects"
# The model vector's slot names ("mass", "drag", ...) name the quantities the slots hold,
# which several effects write; they are not effect ids.
NOT_ENGINE = {ROOT / "simulator" / "plant.py"}


def test_every_effect_is_one_module_named_by_its_id():
    files = sorted(p.stem for p in EFFECTS_DIR.glob("*.py") if p.stem != "__init__")
    assert files == sorted(EFFECT_IDS)
    for module in MODULES:
        assert module.__name__ == f"quadgs.effects.{module.ENTRY.id}"
        assert module.ENTRY.definition is module.DEFINITION
        assert module.ENTRY.analysis is module.ANALYSIS
    assert sorted(m.__name__ for m in TIE_ORDER) == sorted(m.__name__ for m in MODULES)
    assert [e.id for e in effects.ENTRIES] == list(EFFECT_IDS)


def test_an_entry_joining_two_ids_is_refused():
    with pytest.raises(RegistryError, match="'mass' joined to the analysis of 'drag'"):
        Entry(mass.DEFINITION, drag.ANALYSIS)


def test_the_simulator_takes_parsed_effects_only():
    with pytest.raises(EffectError, match=r"'mass:delta_kg=0\.1' is not parsed"):
        build_model(["mass:delta_kg=0.1"])
    heavier = build_model(effects.parse_effects(["mass:delta_kg=0.1"]))
    assert not np.array_equal(heavier, build_model())


def id_literals(source: str, ids: set[str]) -> list[tuple[int, str]]:
    """(line, id) of every effect-id string compared, used as a dict key or as an index."""
    found = []

    def hit(node: ast.AST | None) -> None:
        if isinstance(node, ast.Constant) and node.value in ids:
            found.append((node.lineno, node.value))

    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            for operand in (node.left, *node.comparators):
                hit(operand)
                if isinstance(operand, ast.Tuple | ast.List | ast.Set):
                    for elt in operand.elts:
                        hit(elt)
        elif isinstance(node, ast.Dict):
            for key in node.keys:
                hit(key)
        elif isinstance(node, ast.Subscript):
            hit(node.slice)
    return sorted(found)


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("if e.id == 'mass':\n    pass", [(1, "mass")]),
        ("x = e in ('drag', 'other')", [(1, "drag")]),
        ("NEUTRAL = {'inertia': 1.0}", [(1, "inertia")]),
        ("y = table['latency']", [(1, "latency")]),
        ("Mass('mass', '', ('delta_kg',))\nz = 'drag'", []),
    ],
)
def test_the_literal_finder_finds_comparisons_keys_and_indices(source, expected):
    assert id_literals(source, set(EFFECT_IDS)) == expected


def test_no_effect_id_is_special_cased_outside_its_module():
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        if EFFECTS_DIR in path.parents or path in NOT_ENGINE:
            continue
        for line, effect_id in id_literals(path.read_text(), set(EFFECT_IDS)):
            bad.append(f"{path.relative_to(ROOT.parent)}:{line}: {effect_id!r}")
    assert not bad, "give the effect's entry a property instead:\n" + "\n".join(bad)
