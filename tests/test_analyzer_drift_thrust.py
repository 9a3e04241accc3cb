"""A drifting gyro's thrust loss: the tilt the firmware's estimate lags by, on short flights."""

from __future__ import annotations

import math

import pytest

from quadgs.analyzer.core import analyze
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate
from quadgs.simulator.scripts import Script, Segment

DURATION_S = 60.0
DRIFT = "gyro_bias_drift:x=0.2,y=0.5,z=0.1"


def _flight(path, effects: list[str]):
    """Height steps, pitch doublets and a hover, landed for the last 9 s."""
    land_s = DURATION_S - 9.0
    script = Script(
        DURATION_S,
        (
            Segment("ground", 0.0, 3.0),
            Segment("steps", 3.0, 0.5 * land_s, (0.3, 0.5, 0.4)),
            Segment("pitch_doublets", 0.5 * land_s, 0.75 * land_s, (0.4,), math.radians(6), 1.2),
            Segment("hover", 0.75 * land_s, land_s, (0.45,)),
            Segment("ground", land_s, DURATION_S),
        ),
    )
    commands = list(script.commands())
    simulate(commands, DURATION_S, seed=3, effects=parse_effects(effects)).write_recording(path)
    return analyze(path, closed_loop=False)


@pytest.mark.timeout(300)
def test_a_drifting_gyro_s_tilt_lag_is_not_read_as_a_sagging_pack(tmp_path):
    # The controller levels the firmware's estimate, which lags a ramping gyro by
    # T b t / (K g): the vehicle flies tilted by that (12 deg in pitch by 50 s here) and
    # lifts cos of it of its thrust, a loss growing as t^2 that the nominal height model,
    # projecting the thrust with the estimated tilt, misses. Without the drift's own height
    # column a sagging pack took it.
    result = _flight(tmp_path / "drift.csv", [DRIFT])
    assert result.verdict == ["gyro_bias_drift"]
    (drift,) = result.findings
    assert drift.parameters["y"] == pytest.approx(0.5, rel=0.05)
    assert drift.parameters["x"] == pytest.approx(0.2, rel=0.05)


@pytest.mark.timeout(300)
def test_a_sagging_pack_is_still_named_beside_a_drifting_gyro(tmp_path):
    result = _flight(tmp_path / "both.csv", [DRIFT, "battery_sag:rate_per_s=0.0003"])
    assert sorted(result.verdict) == ["battery_sag", "gyro_bias_drift"]
    sag = next(f for f in result.findings if f.effect == "battery_sag")
    # 3.1 % of the thrust lost by the 51 s landing (0.0003 per second of rotor speed).
    assert sag.parameters["_thrust_loss_at_end"] == pytest.approx(0.031, rel=0.25)
