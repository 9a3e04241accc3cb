"""The joint model search on flights with more than one effect (docs/analyzer.md)."""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import Basis
from quadgs.analyzer.scenarios import commands_for
from quadgs.effects.battery_sag import BatterySag
from quadgs.effects.mass import Mass
from quadgs.simulator.batch import simulate
from quadgs.simulator.params import NOMINAL

DURATION_S = 45.0


def _schedule(t: float) -> tuple[float, float, float]:
    """Hover at 0.3 m, a roll step at 20 s, hover at 0.5 m, land at 42 s."""
    if t < 2.0 or t >= 42.0:
        return 0.0, 0.0, 0.0
    if 20.0 <= t < 22.0:
        return 0.1, 0.0, 0.45
    return 0.0, 0.0, 0.3 if t < 20.0 else 0.5


@pytest.fixture(scope="module")
def commands():
    return commands_for(_schedule, DURATION_S)


@pytest.fixture(scope="module")
def basis(tmp_path_factory, commands):
    path = tmp_path_factory.mktemp("joint") / "flight.csv"
    simulate(commands, DURATION_S, seed=3).write_recording(path)
    return Basis(load_flight(path, NOMINAL), NOMINAL)


def test_thrust_effects_of_sizes_no_vehicle_shows_are_refused(basis):
    # Fitted together as stand-ins, a mass step and a battery ramp run to large opposite
    # values; a quarter of the vehicle's mass and 30 % of its thrust are where that starts.
    mass = Mass("mass")
    assert mass.implausible(basis, None, np.array([0.1]), np.array([0.01])) == ""
    assert "not a payload" in mass.implausible(basis, None, np.array([-0.43]), np.array([0.01]))
    sag = BatterySag("battery_sag", "time")
    t_end = float(basis.flight.t_s[basis.flight.airborne][-1])
    loss_per_s = 0.05 / (2 * t_end)  # 5 % by the end
    assert sag.implausible(basis, None, np.array([loss_per_s]), np.array([0.0])) == ""
    reason = sag.implausible(basis, None, np.array([10 * loss_per_s]), np.array([0.0]))
    assert "50 % thrust lost" in reason
