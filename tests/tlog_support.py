"""A made-up quadcopter flight written as a MAVLink telemetry log (``.tlog``) with pymavlink,
as Mission Planner and QGroundControl record one: 40 s, take-off at 5 s to a 2 m hover,
landing at 32 s. The ground station's own heartbeats are in it (MAVLink 1), the vehicle's
messages are MAVLink 2 and arrive in bursts, a few frames are logged twice and a few bytes
of noise sit between two frames."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import all as mavlink

G_MPS2 = 9.80665
DURATION_S = 40.0
RATE_HZ = 10.0
HOVER_M = 2.0
TAKEOFF_S, LANDING_S = 5.0, 32.0
HOVER_CMD = 0.5
#: Receive time of the first frame [s since 1970] and the vehicle's boot clock then [s].
T0_S, BOOT0_S = 1_700_000_000.0, 120.0
#: The station receives the vehicle's frames in bursts this long [s].
BURST_S = 0.5
PARAMS = {"FRAME_CLASS": 1, "FRAME_TYPE": 1, "MOT_PWM_MIN": 1000, "MOT_PWM_MAX": 2000}


def height_m(t_s: np.ndarray) -> np.ndarray:
    """The flight's height [m] (smooth climb and descent)."""
    up = np.clip((t_s - TAKEOFF_S) / 3.0, 0, 1) * np.clip((LANDING_S - t_s) / 3.0, 0, 1)
    return HOVER_M * (3 * up**2 - 2 * up**3)


def write_tlog(path: Path, mav_type: int = mavlink.MAV_TYPE_QUADROTOR) -> Path:
    """Write the flight to ``path`` (the vehicle's HEARTBEAT says ``mav_type``); returns it."""
    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    station = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    t = np.arange(0.0, DURATION_S, 1.0 / RATE_HZ)
    h = height_m(t)
    v_up = np.gradient(h, t)
    a_up = np.gradient(v_up, t)
    air = h > 0.01
    # Thrust 4 k u^2 = g + a_up with k set by the hover command.
    k = G_MPS2 / (4 * HOVER_CMD**2)
    u = np.where(air, np.sqrt(np.maximum(G_MPS2 + a_up, 0.1) / (4 * k)), 0.05)
    roll = np.where(air, 0.03 * np.sin(t), 0.0)
    out = bytearray()

    def put(t_s: float, msg, sender=vehicle, v1: bool = False) -> bytes:
        frame = msg.pack(sender, force_mavlink1=v1)
        sender.seq = (sender.seq + 1) % 256  # as MAVLink.send does; pack alone does not
        out.extend(struct.pack(">Q", round((T0_S + t_s) * 1e6)) + frame)
        return frame

    for name, value in PARAMS.items():
        put(0.0, vehicle.param_value_encode(name.encode(), value, 9, len(PARAMS), 0))
    for i, tk in enumerate(t):
        # Received at the end of its burst: the receive times say little of when it was sent.
        rx = (np.floor(tk / BURST_S) + 1) * BURST_S
        boot_ms = round((BOOT0_S + tk) * 1000)
        if i % 10 == 0:
            armed = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if 2 < tk < 36 else 0
            put(rx, vehicle.heartbeat_encode(mav_type, 3, 81 | armed, 5, 4))
            put(rx, station.heartbeat_encode(6, 8, 0, 0, 0), station, v1=True)
            put(
                rx,
                vehicle.sys_status_encode(
                    0, 0, 0, 0, round(1000 * (16.4 - tk / 40)), 1500, 80, 0, 0, 0, 0, 0, 0
                ),
            )
        put(
            rx,
            vehicle.attitude_encode(
                boot_ms, roll[i], 0.0, 0.5, 0.03 * np.cos(tk) * air[i], 0.0, 0.0
            ),
        )
        f_up = G_MPS2 + a_up[i] if air[i] else G_MPS2
        acc = [0, round(1000 * f_up * np.sin(roll[i]) / G_MPS2), round(-1000 * f_up / G_MPS2)]
        put(rx, vehicle.scaled_imu_encode(boot_ms, *acc, 0, 0, 0, 0, 0, 0))
        pwm = [round(1000 + 1000 * u[i])] * 4
        frame = put(
            rx, vehicle.servo_output_raw_encode(boot_ms * 1000, 0, *pwm, 1500, 1500, 1500, 1500)
        )
        if i in (50, 150):
            out.extend(struct.pack(">Q", round((T0_S + rx) * 1e6)) + frame)
        if i == 100:
            out.extend(b"\x00\x17noise")
        put(rx, vehicle.local_position_ned_encode(boot_ms, 0.0, 0.0, -h[i], 0.0, 0.0, -v_up[i]))
        put(rx, vehicle.vfr_hud_encode(0.0, 0.0, 0, round(100 * u[i]), h[i], v_up[i]))
    path.write_bytes(bytes(out))
    return path
