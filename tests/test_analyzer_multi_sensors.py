"""The sensor and attitude candidates on short flights with several effects at once."""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.analyzer.core import analyze
from quadgs.analyzer.scenarios import commands_for
from quadgs.simulator.batch import simulate

DURATION_S = 45.0
#: Set down facing away from north: the take-off turn gives the compass channels a span.
HEADING_DEG = 100.0


def _schedule(t: float) -> tuple[float, float, float]:
    """A 0.5 m hover with a roll and a pitch doublet every 8 s, landed from 36 s."""
    if t < 2.0 or t >= 36.0:
        return 0.0, 0.0, 0.0
    phase = (t - 2.0) % 8.0
    amp = np.radians(8.0)
    roll = amp if 4 <= phase < 5 else (-amp if 5 <= phase < 6 else 0.0)
    pitch = amp if 6 <= phase < 7 else (-amp if 7 <= phase < 8 else 0.0)
    return float(roll), float(pitch), 0.5


def _flight(tmp_path, effects: list[str], seed: int = 7):
    path = tmp_path / "flight.csv"
    commands = commands_for(_schedule, DURATION_S)
    simulate(
        commands, DURATION_S, seed=seed, effects=effects, heading_deg=HEADING_DEG
    ).write_recording(path)
    return path


def test_a_drifting_yaw_gyro_is_read_from_the_compass_not_taken_for_soft_iron(tmp_path):
    # The gyro-integrated yaw runs ahead of the compass by the ramp's integral, a bend in
    # every heading segment: without its own column it was read as a soft-iron error.
    effects = ["gyro_bias_drift:x=0.2,y=-0.15,z=0.6", "mag_inclination:deg=45"]
    result = analyze(_flight(tmp_path, effects), closed_loop=False)
    assert sorted(result.verdict) == ["gyro_bias_drift", "mag_inclination"]
    drift = next(f for f in result.findings if f.effect == "gyro_bias_drift")
    assert drift.parameters["z"] == pytest.approx(0.6, rel=0.25)
    assert drift.parameters["x"] == pytest.approx(0.2, rel=0.25)
