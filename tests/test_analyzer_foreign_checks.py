"""Each number a finding on an identified vehicle states is set beside the log's own
measurement of it: a ground effect's lift near the floor against the thrust per command the
log shows in its lowest height bin (a simulated quad flown low, written as a PX4 ULog with
its accelerometer), and said where the log cannot show it."""

from __future__ import annotations

import re

import numpy as np
import pytest

from quadgs.analyzer.core import analyze
from quadgs.importers.multirotor_ulog import ulog_bytes
from quadgs.simulator.multirotor import (
    MultirotorEffects,
    random_airframe,
    random_plan,
    simulate_multirotor,
)

CHECK = re.compile(
    r"At [0-9.]+-[0-9.]+ m the fit gives ([+-][0-9.]+) % and the log's own thrust per "
    r"command ([+-][0-9.]+) % against free air"
)
#: The simulated ground effect's a = k (R / 4)^2 [m^2] of the fixture's k = 3, R = 0.15 m.
A_TRUE_M2 = 3.0 * (0.15 / 4) ** 2


@pytest.fixture(scope="module")
def low_flight(tmp_path_factory):
    rng = np.random.default_rng(29)
    params = random_airframe(rng, 4)
    plan = random_plan(rng, False, True)
    effects = MultirotorEffects(ground_effect_k=3.0, rotor_radius_m=0.15)
    flight = simulate_multirotor(params, plan, effects, seed=29)
    path = tmp_path_factory.mktemp("ge") / "low.ulg"
    path.write_bytes(ulog_bytes(flight))
    return path


def test_a_ground_effect_is_stated_beside_the_logs_own_lift_near_the_floor(low_flight):
    result = analyze(low_flight, closed_loop=False)
    found = [f for f in result.findings if f.effect == "ground_effect"]
    assert found, [f.effect for f in result.findings]
    said = CHECK.search(found[0].explanation)
    assert said, found[0].explanation
    fitted, measured = float(said.group(1)), float(said.group(2))
    assert measured > 3.0  # the floor lifts in the log itself
    assert fitted == pytest.approx(measured, abs=3.0)
    # Fitted on the flight alone: the last seconds, a few centimetres up with the motors
    # near hover (on a real vehicle: on the floor under power), are not flight.
    assert found[0].parameters["a_m2"] == pytest.approx(A_TRUE_M2, rel=0.1)
