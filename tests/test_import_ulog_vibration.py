"""PX4's vibration metrics, as each version logs them (written with the ULog encoder): the
estimator's own vibe[] before 1.11 (PX4 v1.9's esc_status log has only these) and
vehicle_imu_status's accelerometer and gyro metrics after; each is imported in its own unit
and stated over the airborne time."""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.analyzer.identified_evidence import vibration_lines
from quadgs.importers.detect import import_log
from quadgs.importers.ulog_encode import ULogWriter

START_US = 1_000_000


def _write(path, old: bool):
    w = ULogWriter(START_US)
    w.format("actuator_outputs", "uint64_t timestamp;uint32_t noutputs;float[16] output")
    if old:
        w.format("estimator_status", "uint64_t timestamp;float[3] vibe")
    else:
        w.format(
            "vehicle_imu_status",
            "uint64_t timestamp;float accel_vibration_metric;float gyro_vibration_metric",
        )
    w.parameter("MAV_TYPE", 2)
    out = w.subscribe("actuator_outputs")
    topic = w.subscribe("estimator_status" if old else "vehicle_imu_status")
    for k in range(100):
        t = START_US + 100_000 * k  # 10 Hz for 10 s
        # Shakier in the second half (the airborne part the lines are asked about).
        level = 1.0 if k < 50 else 3.0
        w.data(out, {"timestamp": t, "noutputs": 4, **{f"output[{i}]": 1500 for i in range(4)}})
        if old:
            vibe = {"vibe[0]": 1e-6 * level, "vibe[1]": 0.002 * level, "vibe[2]": 0.05 * level}
            w.data(topic, {"timestamp": t, **vibe})
        else:
            w.data(
                topic,
                {
                    "timestamp": t,
                    "accel_vibration_metric": 0.4 * level,
                    "gyro_vibration_metric": 0.01 * level,
                },
            )
    path.write_bytes(w.to_bytes())
    return path


@pytest.mark.parametrize("old", [True, False])
def test_vibration_metrics_in_their_units(tmp_path, old):
    table = import_log(_write(tmp_path / "vibe.ulg", old))
    airborne = np.linspace(5.0, 9.9, 50)
    lines = " ".join(vibration_lines(table, airborne))
    if old:
        assert "vibration_mps2" not in table  # a delta velocity is no acceleration
        np.testing.assert_allclose(table["vibe_delta_velocity_mps"].values[:2], 0.05, rtol=1e-6)
        np.testing.assert_allclose(table["vibe_delta_angle_rad"].values[-1], 0.006, rtol=1e-6)
        assert "delta-velocity vibration (from estimator_status.vibe[2]) median 0.15 m/s" in lines
        assert "delta-angle vibration (from estimator_status.vibe[1]) median 0.006 rad" in lines
    else:
        assert "vibe_delta_velocity_mps" not in table
        np.testing.assert_allclose(table["gyro_vibration_radps"].values[0], 0.01, rtol=1e-6)
        assert "median 1.2 m/s^2" in lines
        assert "gyro vibration (from vehicle_imu_status.gyro_vibration_metric) median 0.03" in lines
