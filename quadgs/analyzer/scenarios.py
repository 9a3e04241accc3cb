"""Command scripts as the station sends them, for evaluation flights and closed-loop replays.

A v2 flight: the full telemetry profile, ARM with the stick down, then the setpoints
(roll, pitch, height; VAR 1, 2, 3) and a heartbeat (VAR 5) at 20 Hz, as PROTOCOL.md's
station does; without the 20 Hz stream the failsafe would land the vehicle.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from quadgs.protocol.uplink import (
    MOTORS_ARM,
    MOTORS_KILL,
    Var,
    height_ref_to_value,
    pitch_ref_to_value,
    roll_ref_to_value,
)

SEND_PERIOD_S = 0.05  # the station's 20 Hz setpoint stream
ARM_AT_S = 1.0  # after the v2 boot (about 0.5 s)

#: A setpoint schedule: t [s since power-on] -> (roll_ref [rad], pitch_ref [rad], h_ref [m]).
Schedule = Callable[[float], tuple[float, float, float]]


@dataclass(frozen=True)
class Scenario:
    """A named flight: its setpoint schedule and length.

    Attributes
    ----------
    name : str
        Short name (used in file names).
    duration_s : float
        Flight length from power-on [s].
    schedule : callable
        Setpoints at each time; height 0 (stick down) before take-off and after landing.
    """

    name: str
    duration_s: float
    schedule: Schedule


def commands_for(
    schedule: Schedule, duration_s: float, arm_at_s: float = ARM_AT_S
) -> list[tuple[float, int, int]]:
    """The station's packets for a schedule: ARM (stick down), then setpoints at 20 Hz.

    Parameters
    ----------
    schedule : callable
        ``t -> (roll_ref_rad, pitch_ref_rad, height_ref_m)``.
    duration_s : float
        Until when to send [s since power-on].
    arm_at_s : float
        When to arm [s since power-on].

    Returns
    -------
    list of (t_s, var, value)
    """
    cmds: list[tuple[float, int, int]] = [
        (arm_at_s - 0.1, int(Var.HEIGHT), height_ref_to_value(0.0)),
        (arm_at_s, int(Var.MOTORS), MOTORS_ARM),
    ]
    for counter, t in enumerate(np.arange(arm_at_s + SEND_PERIOD_S, duration_s, SEND_PERIOD_S)):
        roll, pitch, height = schedule(float(t))
        t = round(float(t), 4)
        cmds.append((t, int(Var.ROLL), roll_ref_to_value(roll)))
        cmds.append((t, int(Var.PITCH), pitch_ref_to_value(pitch)))
        cmds.append((t, int(Var.HEIGHT), height_ref_to_value(min(max(height, 0.0), 1.0))))
        cmds.append((t, int(Var.HEARTBEAT), counter % 255))
    return cmds


def _flight(
    take_off_s: float, land_s: float, body: Callable[[float], tuple[float, float, float]]
) -> Schedule:
    def schedule(t: float) -> tuple[float, float, float]:
        if t < take_off_s or t >= land_s:
            return 0.0, 0.0, 0.0
        return body(t - take_off_s)

    return schedule


def _hover(height_m: float) -> Callable[[float], tuple[float, float, float]]:
    return lambda t: (0.0, 0.0, height_m)


def _steps(heights_m: Sequence[float], dwell_s: float) -> Callable[[float], tuple]:
    def body(t: float) -> tuple[float, float, float]:
        k = min(int(t // dwell_s), len(heights_m) - 1)
        return 0.0, 0.0, heights_m[k]

    return body


def _doublets(height_m: float, axis: int, amp_rad: float, period_s: float) -> Callable:
    def body(t: float) -> tuple[float, float, float]:
        phase = (t % (4 * period_s)) / period_s
        if t < 3.0:
            value = 0.0
        elif phase < 1:
            value = amp_rad
        elif phase < 2:
            value = -amp_rad
        else:
            value = 0.0
        return (value, 0.0, height_m) if axis == 0 else (0.0, value, height_m)

    return body


def _mixed(t: float) -> tuple[float, float, float]:
    heights = (0.4, 0.6, 0.3, 0.5)
    h = heights[int(t // 10.0) % len(heights)]
    phase = t % 10.0
    roll = np.radians(6.0) if 4.0 <= phase < 5.0 else (-np.radians(6.0) if 5 <= phase < 6 else 0)
    pitch = np.radians(6.0) if 7.0 <= phase < 8.0 else (-np.radians(6.0) if 8 <= phase < 9 else 0)
    return float(roll), float(pitch), h


def scenarios() -> dict[str, Scenario]:
    """The evaluation's command scripts by name (all v2, full profile)."""
    deg = np.radians
    return {
        "hover_low_high": Scenario(
            "hover_low_high", 60.0, _flight(2.0, 56.0, _steps((0.25, 0.25, 0.55, 0.55), 13.0))
        ),
        "long_hover": Scenario("long_hover", 160.0, _flight(2.0, 155.0, _hover(0.5))),
        "roll_doublets": Scenario(
            "roll_doublets", 60.0, _flight(2.0, 56.0, _doublets(0.5, 0, float(deg(8.0)), 1.5))
        ),
        "pitch_doublets": Scenario(
            "pitch_doublets", 60.0, _flight(2.0, 56.0, _doublets(0.45, 1, float(deg(8.0)), 1.5))
        ),
        "height_steps": Scenario(
            "height_steps",
            60.0,
            _flight(2.0, 56.0, _steps((0.3, 0.6, 0.4, 0.7, 0.35, 0.55, 0.25, 0.5), 6.5)),
        ),
        "mixed": Scenario("mixed", 90.0, _flight(2.0, 86.0, _mixed)),
    }


def kill_commands(t_s: float) -> list[tuple[float, int, int]]:
    """A KILL packet at ``t_s`` (three times, as the station sends it)."""
    return [(t_s + 0.001 * k, int(Var.MOTORS), MOTORS_KILL) for k in range(3)]
