"""The yaw axis beside a weak motor (docs/analyzer.md, "The yaw axis beside a weak motor"):
K = K_M / K_T read on the yaw gyro's own reading, and the held-out blocks weighed by how
much of the effect each holds."""

from __future__ import annotations

import math

import pytest

from quadgs.analyzer import core
from quadgs.analyzer.scenarios import commands_for
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate

DURATION_S = 60.0
#: Set down facing away from north: the take-off turn is the one yaw manoeuvre.
SET_DOWN_DEG = -100.0
WEAK_MOTOR = "motor_gain:motor=2,scale=0.956"


def _doublets(t: float) -> tuple[float, float, float]:
    """Hover at 0.5 m with alternating 6 deg roll and pitch doublets (0.5 s half period)."""
    if t < 2.0 or t >= DURATION_S - 2.0:
        return 0.0, 0.0, 0.0
    if 5.0 <= t < DURATION_S - 5.0:
        k = int((t - 5.0) // 0.5)
        value = math.radians(6.0) if k % 2 == 0 else -math.radians(6.0)
        return (value, 0.0, 0.5) if (k // 4) % 2 == 0 else (0.0, value, 0.5)
    return 0.0, 0.0, 0.5


def _found(path, *effects: str) -> dict[str, dict[str, float]]:
    commands = commands_for(_doublets, DURATION_S)
    flight = simulate(
        commands, DURATION_S, seed=7, effects=parse_effects(effects), heading_deg=SET_DOWN_DEG
    )
    flight.write_recording(path)
    result = core.analyze(path, closed_loop=False)
    return {f.effect: f.parameters for f in result.findings}


def test_a_yaw_torque_beside_a_weak_motor_is_read_on_the_yaw_gyro_and_the_take_off_turn(
    tmp_path,
):
    # Standard-set flight 3's weak motor and K. The nominal yaw column beside the motor is
    # the trim the controller cancels (it read K 4 % low); on the reading the take-off
    # turn's block holds most of the evidence and three blocks of hover lost a few units of
    # chi-square each, so the block vote refused it. Main names the motor alone.
    found = _found(tmp_path / "yaw.csv", WEAK_MOTOR, "yaw_torque:k=0.029")
    assert found["motor_gain"]["scale"] == pytest.approx(0.956, abs=0.002)
    assert found["yaw_torque"]["k"] == pytest.approx(0.029, abs=0.0015)


def test_the_weak_motor_alone_names_no_yaw_torque(tmp_path):
    # The same flight with the nominal K: the weighed vote lets no yaw torque in.
    found = _found(tmp_path / "motor.csv", WEAK_MOTOR)
    assert set(found) == {"motor_gain"}


def test_a_yaw_torque_is_read_beside_a_gyro_scale(tmp_path):
    # Standard-set flight 19's gyro scale and K. The gyro scale reads its yaw gyro at the
    # mean of the roll and pitch scales, in the take-off turn and in the yaw rate, so the
    # yaw torque is judged beside it; it had been excluded by an accepted gyro scale (19
    # missed it), and where allowed without the yaw rate in the scale it read K x scale.
    found = _found(tmp_path / "scale.csv", "gyro_scale:x=1.05,y=1.05,z=1.05", "yaw_torque:k=0.0217")
    assert found["gyro_scale"]["z"] == pytest.approx(1.05, abs=0.02)
    assert found["yaw_torque"]["k"] == pytest.approx(0.0217, abs=0.0008)
