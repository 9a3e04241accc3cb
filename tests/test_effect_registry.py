"""The effect registry: both halves name the same ids, the page and CLI come from it, ranges
are enforced, and every entry's declared channels are the ones its candidates read."""

from __future__ import annotations

from pathlib import Path

import pytest

from quadgs.analyzer import effects_doc
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import Basis
from quadgs.analyzer.registry import (
    ANALYSES,
    BY_ID,
    RegistryError,
    check,
    conflicts,
    entries,
    library,
)
from quadgs.analyzer.scenarios import commands_for
from quadgs.cli import main
from quadgs.effects import EFFECT_IDS, REGISTRY, parse_effect
from quadgs.simulator.batch import simulate
from quadgs.simulator.effects import EffectError

DOCS = Path(__file__).resolve().parents[1] / "docs" / "effects.md"


def test_every_id_has_both_halves():
    check()
    assert [e.id for e in entries()] == list(EFFECT_IDS)
    assert {c.effect for c in library()} == set(EFFECT_IDS)


def test_an_id_on_one_side_only_is_refused():
    sim_only = dict(REGISTRY)
    analysis_only = dict(BY_ID)
    del analysis_only["drag"]
    with pytest.raises(RegistryError, match="'drag' has a simulator entry but no analysis"):
        check(sim_only, analysis_only)
    del sim_only["mass"]
    with pytest.raises(RegistryError, match="'mass' has an analysis but no simulator entry"):
        check(sim_only, BY_ID)


def test_docs_page_is_current():
    assert DOCS.read_text() == effects_doc.markdown(), (
        "docs/effects.md is stale: run `quadgs effects --markdown > docs/effects.md`"
    )


def test_far_outside_range_is_refused_with_the_range():
    with pytest.raises(EffectError) as info:
        parse_effect("mass:delta_kg=50")
    assert "delta_kg=50 is outside [-0.5, 1] kg (realistic: -0.1 to 0.2 kg)" in str(info.value)


@pytest.mark.parametrize("effect_id", EFFECT_IDS)
def test_defaults_and_realistic_ranges_lie_in_the_allowed_range(effect_id):
    for name, p in REGISTRY[effect_id].params.items():
        assert p.low <= p.default <= p.high, name
        if p.typical is not None:
            assert p.low <= p.typical[0] < p.typical[1] <= p.high, name
        parse_effect(f"{effect_id}:{name}={p.default}")


def test_cli_lists_and_describes(capsys):
    assert main(["effects"]) == 0
    out = capsys.readouterr().out
    for effect_id in EFFECT_IDS:
        assert effect_id in out
    assert "delta_kg=0.05 kg [-0.5 .. 1; realistic -0.1 .. 0.2]" in out
    assert main(["effects", "latency"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("latency: delay between")
    assert "0 .. 1.2" in out


def test_cli_unknown_effect_is_one_line_and_exit_2(capsys):
    assert main(["effects", "wind"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown effect 'wind'" in err


def _schedule(t: float) -> tuple[float, float, float]:
    if t < 2.0 or t >= 42.0:
        return 0.0, 0.0, 0.0
    if 20.0 <= t < 22.0:
        return 0.1, 0.0, 0.45
    return 0.0, 0.0, 0.3 if t < 20.0 else 0.5


def test_declared_channels_are_the_ones_the_candidates_read(tmp_path):
    # A start facing east gives the take-off turn; the landing gives the rest channels.
    path = tmp_path / "flight.csv"
    simulate(commands_for(_schedule, 50.0), 50.0, seed=3, heading_deg=90.0).write_recording(path)
    basis = Basis(load_flight(path))
    for analysis in ANALYSES:
        read: set[str] = set()
        for cand in analysis.candidates():
            design = cand.design(basis, cand.grid(basis)[0])
            for col in design.linear:
                read |= set(col)
            read |= set(design.offset or {})
        assert read, analysis.id
        assert read <= set(analysis.channels), (analysis.id, read)
        assert set(analysis.channels) <= set(basis.channels), analysis.id


def test_a_lag_on_a_motor_of_the_accepted_spin_pair_may_not_join_it():
    # The spin pair's reading of a weak motor leaves out the motor's roll or pitch moment; a
    # lag on one of the pair's motors read that moment again (multi-set flight 28).
    lib = {c.label: c for c in library()}
    pair = lib["motor_gain (motor 1 or 3, thrust and yaw)"]
    for motor in (1, 3):
        assert conflicts(lib[f"motor_lag (motor {motor})"], pair)
        assert conflicts(pair, lib[f"motor_lag (motor {motor})"])
    assert not conflicts(lib["motor_lag (motor 2)"], pair)
    assert not conflicts(lib["motor_lag (all motors)"], pair)
    # A weak motor read from its moment leaves a lag on it free.
    assert not conflicts(lib["motor_lag (motor 3)"], lib["motor_gain (motor 3)"])
