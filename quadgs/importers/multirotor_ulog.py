"""A simulated multirotor flight as a PX4 ULog (topics named as PX4 1.14 names them).

Written with :class:`quadgs.importers.ulog_encode.ULogWriter`: ``actuator_motors``,
``vehicle_attitude``, ``vehicle_angular_velocity``, ``sensor_combined`` (accelerometer and
gyro), ``vehicle_local_position``, ``vehicle_attitude_setpoint``, ``battery_status`` and
``vehicle_status``, with the frame in the control-allocation parameters (``CA_ROTOR*``;
``KM > 0`` for a counter-clockwise rotor, as PX4 has it). Pure: returns bytes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from quadgs.importers.rotations import euler_to_quat
from quadgs.importers.ulog_encode import ULogWriter
from quadgs.simulator.multirotor import MultirotorFlight, frame_geometry

#: PX4's MAV_TYPE of each motor count.
MAV_TYPE = {4: 2, 6: 13, 8: 14}
TOPICS = (
    ("actuator_motors", "uint64_t timestamp;float[12] control"),
    ("vehicle_attitude", "uint64_t timestamp;float[4] q"),
    ("vehicle_angular_velocity", "uint64_t timestamp;float[3] xyz"),
    ("sensor_combined", "uint64_t timestamp;float[3] gyro_rad;float[3] accelerometer_m_s2"),
    (
        "vehicle_local_position",
        "uint64_t timestamp;float x;float y;float z;float vx;float vy;float vz",
    ),
    ("vehicle_attitude_setpoint", "uint64_t timestamp;float[4] q_d"),
    ("battery_status", "uint64_t timestamp;float voltage_v"),
    ("vehicle_status", "uint64_t timestamp;uint8_t arming_state;uint8_t nav_state"),
)


def ulog_bytes(
    flight: MultirotorFlight, start_us: int = 1_000_000, motor_order: Sequence[int] | None = None
) -> bytes:
    """The flight as a ULog file's bytes.

    Parameters
    ----------
    flight : MultirotorFlight
    start_us : int
        Timestamp of the first sample [us].
    motor_order : sequence of int, optional
        The log's motor i is the simulation's motor ``motor_order[i]`` (0-based), commands
        and CA_ROTOR parameters alike: a log whose numbering is not PX4's default.

    Returns
    -------
    bytes
    """
    p = flight.params
    w = ULogWriter(start_us)
    for name, fields in TOPICS:
        w.format(name, fields)
    w.parameter("MAV_TYPE", MAV_TYPE[p.n_motors])
    w.parameter("CA_ROTOR_COUNT", p.n_motors)
    order = list(range(p.n_motors)) if motor_order is None else list(motor_order)
    xy, spin = frame_geometry(p.frame, p.arm_m)
    xy, spin = xy[order], spin[order]
    u = flight.motor_command[:, order]
    for i in range(p.n_motors):
        w.parameter(f"CA_ROTOR{i}_PX", float(xy[i, 0]))
        w.parameter(f"CA_ROTOR{i}_PY", float(xy[i, 1]))
        w.parameter(f"CA_ROTOR{i}_KM", float(spin[i] * p.cq_m))
    ids = {name: w.subscribe(name) for name, _ in TOPICS}
    c = flight.columns
    q_sp = euler_to_quat(np.column_stack([c["roll_sp"], c["pitch_sp"], c["yaw_sp"]]))
    M = p.n_motors
    for k, t in enumerate(flight.t_s):
        ts = {"timestamp": start_us + round(t * 1e6)}
        motors = {f"control[{i}]": float(u[k, i]) for i in range(M)}
        motors.update({f"control[{i}]": float("nan") for i in range(M, 12)})
        w.data(ids["actuator_motors"], {**ts, **motors})
        w.data(ids["vehicle_attitude"], {**ts, **{f"q[{i}]": c[f"q{i}"][k] for i in range(4)}})
        rates = {f"xyz[{i}]": c[n][k] for i, n in enumerate(("p", "q", "r"))}
        w.data(ids["vehicle_angular_velocity"], {**ts, **rates})
        w.data(
            ids["sensor_combined"],
            {
                **ts,
                **{f"gyro_rad[{i}]": c[n][k] for i, n in enumerate(("p", "q", "r"))},
                **{f"accelerometer_m_s2[{i}]": c[n][k] for i, n in enumerate(("ax", "ay", "az"))},
            },
        )
        w.data(
            ids["vehicle_local_position"],
            {**ts, **{n: c[n][k] for n in ("x", "y", "z", "vx", "vy", "vz")}},
        )
        w.data(
            ids["vehicle_attitude_setpoint"], {**ts, **{f"q_d[{i}]": q_sp[k, i] for i in range(4)}}
        )
        if k % 10 == 0:
            w.data(ids["battery_status"], {**ts, "voltage_v": c["voltage"][k]})
            armed = 2 if c["armed"][k] > 0.5 else 1
            w.data(ids["vehicle_status"], {**ts, "arming_state": armed, "nav_state": 2})
    return w.to_bytes()
