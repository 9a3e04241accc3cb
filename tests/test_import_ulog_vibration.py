"""PX4's vibration metrics, as each version logs them (written with the ULog encoder): the
estimator's own vibe[] before 1.11 (PX4 v1.9's esc_status log has only these),
vehicle_imu_status's metrics as a change of the delta velocity and angle [m/s, rad] in 1.11
and 1.12 (roboto's test.ulg, PX4 1.12.3) and as an acceleration and a rate from 1.13 on.
Each is imported in its own unit and stated over the airborne time against the level PX4's
own Flight Review draws, with when it was above that and which axis, where the log can say."""

from __future__ import annotations

import numpy as np

from quadgs.analyzer.identified_evidence import vibration_lines
from quadgs.importers.detect import import_log
from quadgs.importers.phases import Phases
from quadgs.importers.ulog_encode import ULogWriter

START_US = 1_000_000
IMU_FIELDS = (
    "uint64_t timestamp;float accel_vibration_metric;float gyro_vibration_metric;float[3] var_accel"
)


def _write(path, kind: str, release: int | None = None):
    """10 s at 10 Hz; shakier from 5 s on (the airborne part the lines are asked about)."""
    w = ULogWriter(START_US)
    w.format("actuator_outputs", "uint64_t timestamp;uint32_t noutputs;float[16] output")
    if kind == "estimator":
        w.format("estimator_status", "uint64_t timestamp;float[3] vibe")
    else:
        w.format("vehicle_imu_status", IMU_FIELDS)
    if release is not None:
        w.info("ver_sw_release", release)
    w.parameter("MAV_TYPE", 2)
    out = w.subscribe("actuator_outputs")
    topic = w.subscribe("estimator_status" if kind == "estimator" else "vehicle_imu_status")
    for k in range(100):
        t = START_US + 100_000 * k
        level = 1.0 if k < 50 else 3.0
        if 70 <= k < 80:
            level = 15.0  # a second of hard shaking, 7-8 s
        w.data(out, {"timestamp": t, "noutputs": 4, **{f"output[{i}]": 1500 for i in range(4)}})
        if kind == "estimator":
            vibe = {"vibe[0]": 1e-6 * level, "vibe[1]": 0.002 * level, "vibe[2]": 0.01 * level}
            w.data(topic, {"timestamp": t, **vibe})
        else:
            # Shaking mostly along z: variances of 1, 1 and 16 (m/s^2)^2 times the level.
            var = {f"var_accel[{i}]": v * level for i, v in enumerate((1.0, 1.0, 16.0))}
            metric = {"accel_vibration_metric": 0.4 * level, "gyro_vibration_metric": 0.01 * level}
            w.data(topic, {"timestamp": t, **metric, **var})
    path.write_bytes(w.to_bytes())
    return path


def _phases() -> Phases:
    """The located flight the lines are read against: on the floor to 5 s, airborne after."""
    t = np.arange(0.0, 10.05, 0.1)
    return Phases(
        "height_baro_m", t, np.where(t >= 5.0, 2.0, 0.0), t >= 5.0, 5.0, None, (), (), (0.0, 0.0)
    )


AIRBORNE = _phases()


def test_the_estimators_metric_against_flight_reviews_levels(tmp_path):
    table = import_log(_write(tmp_path / "v19.ulg", "estimator", 0x01090080))
    assert "vibration_mps2" not in table  # a delta velocity is no acceleration
    np.testing.assert_allclose(table["vibe_delta_velocity_mps"].values[:2], 0.01, rtol=1e-6)
    lines = " ".join(vibration_lines(table, AIRBORNE))
    assert "(from estimator_status.vibe[2]): median 0.03 m/s" in lines
    assert "Flight Review" in lines and "green below 0.02, orange to 0.04, red above 0.04" in lines
    assert "the median is in the orange band" in lines
    # When: above 0.02 m/s the whole 4.9 s span, worst (0.15) in the hard second.
    assert "above 0.02 for 5 s of the 5 s airborne" in lines
    assert "the highest, 0.15, at 7.0 s" in lines
    assert "one number for the three axes" in lines
    assert "delta-angle vibration (from estimator_status.vibe[1]) median 0.006 rad" in lines


def test_px4_1_12_imu_metric_is_a_delta_velocity(tmp_path):
    table = import_log(_write(tmp_path / "v112.ulg", "imu", 0x010C0300))
    assert "vibration_mps2" not in table and "gyro_vibration_radps" not in table
    s = table["vibe_delta_velocity_mps"]
    assert s.source.startswith("vehicle_imu_status.accel_vibration_metric (PX4 1.12: a change")
    np.testing.assert_allclose(s.values[0], 0.4, rtol=1e-6)
    lines = " ".join(vibration_lines(table, AIRBORNE))
    # Flight Review draws no level for it, so none is claimed.
    assert "Flight Review" not in lines


def test_px4_1_13_on_an_acceleration_with_its_axis(tmp_path):
    table = import_log(_write(tmp_path / "v115.ulg", "imu", 0x010F0000))
    assert "vibe_delta_velocity_mps" not in table
    np.testing.assert_allclose(table["gyro_vibration_radps"].values[0], 0.01, rtol=1e-6)
    lines = " ".join(vibration_lines(table, AIRBORNE))
    assert "Vibration (from vehicle_imu_status.accel_vibration_metric): median 1.2 m/s^2" in lines
    assert (
        "green below 4.905, orange to 9.81, red above 9.81 m/s^2; the median is in the green band"
        in lines
    )
    assert "above 4.905 for 1 s of the 5 s airborne (longest 7.0-8.0 s" in lines
    assert "most on z (down): medians x 1.73, y 1.73, z 6.93 m/s^2" in lines
    assert "gyro vibration (from vehicle_imu_status.gyro_vibration_metric) median 0.03" in lines


def test_no_version_no_guess(tmp_path):
    table = import_log(_write(tmp_path / "nover.ulg", "imu"))
    assert "vibration_mps2" not in table and "vibe_delta_velocity_mps" not in table
    assert any("does not give its PX4 version" in w for w in table.warnings)
