"""The ULog importer on a log written the way newer PX4 (1.14 on) names its topics, made
here with the ULog encoder: actuator_motors, vehicle_angular_velocity, thrust and torque
setpoints, an attitude setpoint given only as a quaternion, a range finder among two
distance_sensor instances, nested ESC reports and the control-allocation geometry."""

from __future__ import annotations

import math

import numpy as np

from quadgs.importers.detect import import_log
from quadgs.importers.rotations import euler_to_quat
from quadgs.importers.ulog_encode import ULogWriter

START_US = 7_000_000
N = 50
ROTORS = ((0.15, 0.25, 0.05), (-0.15, -0.25, 0.05), (0.15, -0.25, -0.05), (-0.15, 0.25, -0.05))


def _write(path):
    w = ULogWriter(START_US)
    w.format("actuator_motors", "uint64_t timestamp;float[12] control")
    w.format("vehicle_angular_velocity", "uint64_t timestamp;float[3] xyz")
    w.format("vehicle_thrust_setpoint", "uint64_t timestamp;float[3] xyz")
    w.format("vehicle_torque_setpoint", "uint64_t timestamp;float[3] xyz")
    w.format("vehicle_attitude", "uint64_t timestamp;float[4] q")
    w.format("vehicle_attitude_setpoint", "uint64_t timestamp;float[4] q_d")
    w.format("distance_sensor", "uint64_t timestamp;float current_distance;uint8_t orientation")
    w.format("esc_report", "uint64_t timestamp;int32_t esc_rpm;float esc_voltage;float esc_current")
    w.format("esc_status", "uint64_t timestamp;uint8_t esc_count;esc_report[8] esc")
    w.format("vehicle_status", "uint64_t timestamp;uint8_t arming_state;uint8_t nav_state")
    w.parameter("MAV_TYPE", 2)
    w.parameter("CA_ROTOR_COUNT", 4)
    for i, (px, py, km) in enumerate(ROTORS):
        w.parameter(f"CA_ROTOR{i}_PX", px)
        w.parameter(f"CA_ROTOR{i}_PY", py)
        w.parameter(f"CA_ROTOR{i}_KM", km)
    ids = {
        name: w.subscribe(name)
        for name in (
            "actuator_motors",
            "vehicle_angular_velocity",
            "vehicle_thrust_setpoint",
            "vehicle_torque_setpoint",
            "vehicle_attitude",
            "vehicle_attitude_setpoint",
            "esc_status",
            "vehicle_status",
        )
    }
    forward = w.subscribe("distance_sensor", multi_id=0)
    down = w.subscribe("distance_sensor", multi_id=1)
    q_sp = euler_to_quat(np.array([[0.1, -0.2, 1.0]]))[0]
    for k in range(N):
        t = START_US + 500_000 + 20_000 * k  # 50 Hz from 0.5 s after the log's start
        cmd = {f"control[{i}]": 0.4 + 0.01 * i for i in range(4)}
        cmd.update({f"control[{i}]": math.nan for i in range(4, 12)})
        w.data(ids["actuator_motors"], {"timestamp": t, **cmd})
        w.data(ids["vehicle_angular_velocity"], {"timestamp": t, "xyz[0]": 0.01 * k})
        w.data(ids["vehicle_thrust_setpoint"], {"timestamp": t, "xyz[2]": -0.55})
        w.data(ids["vehicle_torque_setpoint"], {"timestamp": t, "xyz[1]": 0.02})
        w.data(ids["vehicle_attitude"], {"timestamp": t, "q[0]": 1.0})
        w.data(
            ids["vehicle_attitude_setpoint"],
            {"timestamp": t, **{f"q_d[{i}]": q_sp[i] for i in range(4)}},
        )
        w.data(forward, {"timestamp": t, "current_distance": 9.0, "orientation": 0})
        w.data(down, {"timestamp": t, "current_distance": 1.0 + 0.01 * k, "orientation": 25})
        esc = {"timestamp": t, "esc_count": 4}
        esc.update({f"esc[{i}].esc_rpm": 5000 + 100 * i for i in range(4)})
        w.data(ids["esc_status"], esc)
        w.data(ids["vehicle_status"], {"timestamp": t, "arming_state": 2, "nav_state": 2})
    path.write_bytes(w.to_bytes())
    return path


def test_newer_px4_names(tmp_path):
    table = import_log(_write(tmp_path / "px4_114.ulg"))
    assert table.motor_count == 4
    motors = table["motor_cmd"]
    assert motors.source.startswith("actuator_motors")
    np.testing.assert_allclose(motors.values[0], [0.40, 0.41, 0.42, 0.43], rtol=1e-6)
    np.testing.assert_allclose(motors.t_s[:2], [0.5, 0.52])
    np.testing.assert_allclose(table["rates_radps"].values[3], [0.03, 0, 0], atol=1e-7)
    assert "vehicle_angular_velocity" in table["rates_radps"].source
    np.testing.assert_allclose(table["collective_cmd"].values, 0.55, rtol=1e-6)
    np.testing.assert_allclose(table["moment_cmd"].values[0], [0, 0.02, 0], atol=1e-7)
    np.testing.assert_allclose(table["attitude_sp_rad"].values[0], [0.1, -0.2, 1.0], atol=1e-6)
    # The downward range finder, not the forward one (the other multi_id instance).
    np.testing.assert_allclose(table["height_range_m"].values[:2], [1.0, 1.01], rtol=1e-6)
    np.testing.assert_array_equal(table["motor_rpm"].values[0], [5000, 5100, 5200, 5300])
    assert table["armed"].values.all() and table.mode_names == ("POSCTL",)
    np.testing.assert_allclose(
        table.vehicle.motor_position_m[:, :2], np.array(ROTORS)[:, :2], rtol=1e-6
    )
    # KM > 0 is a counter-clockwise rotor in PX4.
    np.testing.assert_array_equal(table.vehicle.motor_spin, [-1, -1, 1, 1])
