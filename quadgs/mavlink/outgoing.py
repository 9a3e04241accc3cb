"""What the vehicle tells a MAVLink ground station: telemetry and state as MAVLink 2 messages.

Pure: builds pymavlink message objects, sends nothing. The vehicle knows its attitude, rates,
height and vertical speed, its four PWM widths and whether it is armed; it does not know its
horizontal position or its battery, so LOCAL_POSITION_NED carries x = y = 0 and no
BATTERY_STATUS is sent (SYS_STATUS says the battery is unknown).

| quadgs | MAVLink |
|---|---|
| armed, failsafe, kill | HEARTBEAT base_mode (SAFETY_ARMED), system_status |
| phi, theta, psi, p, q, r | ATTITUDE (rad, rad/s; NED/FRD as MAVLink) |
| z (height up), w (positive down) | LOCAL_POSITION_NED z = -height, vz = w; ALTITUDE |
| pwm1..pwm4 | SERVO_OUTPUT_RAW servo1..servo4 [us] |
| status lines | STATUSTEXT (in 50-byte chunks) |
| rejected lines | SYS_STATUS drop_rate_comm, errors_comm |
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from pymavlink.dialects.v20 import common as mav

#: The vehicle's MAVLink system and component ids (ArduPilot's and PX4's defaults).
SYSTEM_ID = 1
COMPONENT_ID = mav.MAV_COMP_ID_AUTOPILOT1
#: STATUSTEXT carries at most this many bytes per message.
STATUSTEXT_BYTES = 50
_SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_LASER_POSITION
    | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
)
_UINT16_UNKNOWN = 65535


def heartbeat(
    armed: bool | None, failsafe: bool, kill_latched: bool, telemetry: bool
) -> mav.MAVLink_heartbeat_message:
    """The vehicle's 1 Hz HEARTBEAT.

    Parameters
    ----------
    armed : bool or None
        What the telemetry says; ``None`` before a full-profile line (treated as disarmed).
    failsafe : bool
        The station infers the vehicle's failsafe (station.py).
    kill_latched : bool
        KILL was sent and not released by ARM.
    telemetry : bool
        Telemetry arrives (otherwise the state is ``MAV_STATE_UNINIT``).
    """
    base_mode = mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
    if armed:
        base_mode |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    if not telemetry:
        state = mav.MAV_STATE_UNINIT
    elif failsafe:
        state = mav.MAV_STATE_CRITICAL
    elif kill_latched and armed:
        state = mav.MAV_STATE_EMERGENCY
    else:
        state = mav.MAV_STATE_ACTIVE if armed else mav.MAV_STATE_STANDBY
    return mav.MAVLink_heartbeat_message(
        mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_GENERIC, base_mode, 0, state, 3
    )


def sys_status(lines: int, rejected: int) -> mav.MAVLink_sys_status_message:
    """SYS_STATUS: the sensors the vehicle has, link quality, the battery unknown.

    Parameters
    ----------
    lines : int
        Telemetry lines received.
    rejected : int
        Lines rejected (checksum, field count, ...): the link's errors.
    """
    total = lines + rejected
    drop = 0 if total == 0 else round(10000 * rejected / total)  # [c%]
    return mav.MAVLink_sys_status_message(
        _SENSORS,
        _SENSORS,
        _SENSORS,
        0,
        _UINT16_UNKNOWN,
        -1,
        -1,
        drop,
        min(rejected, 65535),
        0,
        0,
        0,
        0,
    )


def _finite(value: float) -> bool:
    return not math.isnan(value) and not math.isinf(value)


def telemetry(kind: str, values: Mapping[str, float], rx_s: float) -> list[mav.MAVLink_message]:
    """The messages one telemetry line makes.

    Parameters
    ----------
    kind : str
        ``"full"`` or ``"basic"`` (height and vertical speed only).
    values : mapping
        The line's fields by full-profile name (PROTOCOL.md).
    rx_s : float
        The station's receive time [s]: the time base of a basic line, which has no ``t_ms``.

    Returns
    -------
    list of MAVLink_message
        ATTITUDE and SERVO_OUTPUT_RAW (full lines), LOCAL_POSITION_NED and ALTITUDE.
    """
    t_ms = values.get("t_ms", math.nan)
    boot_ms = int(t_ms) if _finite(t_ms) else int(rx_s * 1e3)
    boot_ms &= 0xFFFFFFFF
    out: list[mav.MAVLink_message] = []
    if kind == "full":
        attitude = [values.get(n, math.nan) for n in ("phi", "theta", "psi", "p", "q", "r")]
        if all(_finite(v) for v in attitude):
            out.append(mav.MAVLink_attitude_message(boot_ms, *attitude))
        pwm = [values.get(f"pwm{i}", math.nan) for i in (1, 2, 3, 4)]
        if all(_finite(v) for v in pwm):
            widths = [min(max(round(v), 0), 65535) for v in pwm]
            out.append(mav.MAVLink_servo_output_raw_message(boot_ms * 1000, 0, *widths, 0, 0, 0, 0))
    height_m = values.get("z", math.nan)
    w_mps = values.get("w", math.nan)
    if _finite(height_m) and _finite(w_mps):
        out.append(
            mav.MAVLink_local_position_ned_message(boot_ms, 0.0, 0.0, -height_m, 0.0, 0.0, w_mps)
        )
        out.append(
            mav.MAVLink_altitude_message(
                boot_ms * 1000, math.nan, math.nan, height_m, height_m, math.nan, height_m
            )
        )
    return out


def statustext(
    text: str, severity: int = mav.MAV_SEVERITY_INFO, text_id: int = 0
) -> list[mav.MAVLink_statustext_message]:
    """STATUSTEXT messages for ``text``: one, or 50-byte chunks sharing ``text_id`` (1..65535).

    A text of at most 50 bytes goes in one message with id 0, as every ground station reads it.
    """
    data = text.encode("ascii", "replace")
    if len(data) <= STATUSTEXT_BYTES:
        return [mav.MAVLink_statustext_message(severity, data, 0, 0)]
    chunks = [data[i : i + STATUSTEXT_BYTES] for i in range(0, len(data), STATUSTEXT_BYTES)]
    return [
        mav.MAVLink_statustext_message(severity, chunk, text_id, seq)
        for seq, chunk in enumerate(chunks)
    ]


def command_ack(
    command: int, accepted: bool, target_system: int, target_component: int, result: int = -1
) -> mav.MAVLink_command_ack_message:
    """COMMAND_ACK to the sender: ACCEPTED, DENIED, or ``result`` when given (>= 0)."""
    if result < 0:
        result = mav.MAV_RESULT_ACCEPTED if accepted else mav.MAV_RESULT_DENIED
    return mav.MAVLink_command_ack_message(command, result, 0, 0, target_system, target_component)
