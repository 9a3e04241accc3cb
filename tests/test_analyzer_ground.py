"""The ground effect beside another thrust error: read from its shape in height, not its level."""

from __future__ import annotations

import pytest
from sim_support import HOVER_DOUBLETS

from quadgs.analyzer.core import analyze
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate


def _verdict(tmp_path, effects: list[str]):
    path = tmp_path / "flight.csv"
    simulate(
        list(HOVER_DOUBLETS.commands()),
        HOVER_DOUBLETS.duration_s,
        seed=7,
        effects=parse_effects(effects),
    ).write_recording(path)
    result = analyze(path, closed_loop=False)
    return result.verdict, {f.effect: f.parameters for f in result.findings}


@pytest.mark.timeout(300)
def test_the_ground_effect_beside_a_weak_motor_is_read_from_the_take_off_and_landing(tmp_path):
    # At the 0.45 m hover a ground effect of k = 1.7 adds about the 1.2 % of thrust that a
    # motor at 0.975 lacks (standard-set flight 18). Read from its level there, k took the
    # motor's deficit, and the take-off and landing blocks predicted from the hover's k
    # lost: refused by the held-out test. Its change with height within a few seconds
    # (take-off, landing) is the floor's alone.
    verdict, found = _verdict(tmp_path, ["ground_effect:k=1.7", "motor_gain:motor=1,scale=0.975"])
    assert sorted(verdict) == ["ground_effect", "motor_gain"]
    assert found["ground_effect"]["k"] == pytest.approx(1.7, rel=0.15)
    assert found["motor_gain"]["scale"] == pytest.approx(0.975, abs=0.01)
