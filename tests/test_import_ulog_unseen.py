"""The ULog importer and the flight locator on habits of PX4 logs met in the wild (PX4's own
sample logs show each): a battery current of -1 A where none is measured, a standard VTOL
whose hover rotors sit on outputs 5-8, a log made on the bench that never leaves the ground,
and an estimator that starts publishing long after the log does. Each log is written here
with the ULog encoder."""

from __future__ import annotations

import numpy as np

from quadgs.analyzer.core import analyze
from quadgs.analyzer.foreign import locate_import
from quadgs.importers.detect import import_log
from quadgs.importers.ulog_encode import ULogWriter

START_US = 3_000_000
RATE_HZ = 50


def _writer(mav_type: int = 2) -> ULogWriter:
    w = ULogWriter(START_US)
    w.format("actuator_outputs", "uint64_t timestamp;uint32_t noutputs;float[16] output")
    w.format("battery_status", "uint64_t timestamp;float voltage_v;float current_a")
    w.format("vehicle_local_position", "uint64_t timestamp;float x;float y;float z")
    w.format("vehicle_status", "uint64_t timestamp;uint8_t arming_state;uint8_t nav_state")
    w.format("vtol_vehicle_status", "uint64_t timestamp;uint8_t vehicle_vtol_state")
    w.parameter("MAV_TYPE", mav_type)
    w.parameter("PWM_MIN", 1000)
    w.parameter("PWM_MAX", 2000)
    return w


def _fly(
    w: ULogWriter,
    path,
    duration_s: float,
    height_m,
    current_a=lambda t: 8.0,
    outputs=lambda t: [1500.0 + 50 * np.sin(t)] * 4,
    position_from_s: float = 0.0,
    armed_from_s: float = 0.0,
    vtol_state=None,
):
    ids = {
        name: w.subscribe(name)
        for name in ("actuator_outputs", "battery_status", "vehicle_local_position")
    }
    status = w.subscribe("vehicle_status")
    vtol = w.subscribe("vtol_vehicle_status") if vtol_state else None
    for k in range(int(duration_s * RATE_HZ)):
        t = k / RATE_HZ
        ts = START_US + round(t * 1e6)
        out = list(outputs(t))
        w.data(
            ids["actuator_outputs"],
            {
                "timestamp": ts,
                "noutputs": len(out),
                **{f"output[{i}]": v for i, v in enumerate(out)},
            },
        )
        w.data(
            ids["battery_status"], {"timestamp": ts, "voltage_v": 15.8, "current_a": current_a(t)}
        )
        if t >= position_from_s:
            w.data(ids["vehicle_local_position"], {"timestamp": ts, "z": -height_m(t)})
        if k % 10 == 0:
            armed = 2 if t >= armed_from_s else 1
            w.data(status, {"timestamp": ts, "arming_state": armed, "nav_state": 2})
            if vtol is not None:
                w.data(vtol, {"timestamp": ts, "vehicle_vtol_state": vtol_state(t)})
    path.write_bytes(w.to_bytes())
    return path


def _hop(t: float) -> float:
    """On the ground 2 s, up to 1.5 m, down again at 12 s."""
    return float(np.clip(min(t - 2.0, 12.0 - t), 0.0, 1.5))


def test_a_battery_current_of_minus_one_is_no_reading(tmp_path):
    never = import_log(_fly(_writer(), tmp_path / "none.ulg", 14.0, _hop, lambda t: -1.0))
    assert "battery_a" not in never
    assert "battery_v" in never
    assert any("-1 A" in w and "not measured" in w for w in never.warnings), never.warnings
    # A current measured part of the time keeps its readings, the -1 samples as gaps.
    part = import_log(
        _fly(_writer(), tmp_path / "part.ulg", 14.0, _hop, lambda t: -1.0 if t < 5 else 9.0)
    )
    values = part["battery_a"].values
    assert np.isnan(values[part["battery_a"].t_s < 5.0]).all()
    np.testing.assert_allclose(values[part["battery_a"].t_s >= 5.0], 9.0)


def test_a_standard_vtol_is_flown_by_its_hover_rotors(tmp_path):
    w = _writer(mav_type=22)
    w.parameter("VT_MOT_ID", 5678)
    # Outputs 1-4 drive the wing's surfaces and the pusher, 5-8 the hover rotors.
    path = _fly(
        w,
        tmp_path / "vtol.ulg",
        14.0,
        _hop,
        outputs=lambda t: (
            [1500 + 200 * np.sin(t)] * 4 + [1400 + 10 * i + 5 * np.sin(t) for i in range(4)]
        ),
        vtol_state=lambda t: 4 if 6.0 <= t < 9.0 else 3,
    )
    table = import_log(path)
    assert table.motor_count == 4
    assert "VTOL" in (table.vehicle.frame or "")
    motors = table["motor_cmd"]
    assert "output[4,5,6,7]" in motors.source, motors.source
    np.testing.assert_allclose(motors.values[0], [0.40, 0.41, 0.42, 0.43], atol=1e-6)
    fixed_wing = [w for w in table.warnings if "fixed-wing" in w]
    assert fixed_wing and fixed_wing[0].startswith("a VTOL: 3 s"), table.warnings


def test_a_log_that_never_leaves_the_ground_says_so(tmp_path):
    table = import_log(_fly(_writer(), tmp_path / "bench.ulg", 14.0, lambda t: 0.0))
    lines = locate_import(table).lines()
    assert any("never airborne" in line for line in lines), lines
    assert not any("before the log starts" in line for line in lines), lines


def test_a_height_that_starts_late_is_judged_against_the_armed_time(tmp_path):
    # The estimator publishes from 1.5 s, while the vehicle is still disarmed: the flight
    # (armed from 1.8 s) is covered, so it is located.
    late = import_log(
        _fly(_writer(), tmp_path / "late.ulg", 14.0, _hop, position_from_s=1.5, armed_from_s=1.8)
    )
    phases = locate_import(late).phases
    assert phases.height_source == "position_ned_m"
    assert phases.takeoff_s is not None and abs(phases.takeoff_s - 2.3) < 0.5
    # Armed from the start, a height from half-way covers too little: the reason names it.
    half = import_log(_fly(_writer(), tmp_path / "half.ulg", 14.0, _hop, position_from_s=7.0))
    lines = locate_import(half).lines()
    assert any(
        "cannot be located" in line and "position_ned_m covers 7.0-" in line for line in lines
    ), lines


def test_a_log_whose_vehicle_cannot_be_identified_gets_no_verdict(tmp_path):
    result = analyze(_fly(_writer(), tmp_path / "bench.ulg", 14.0, lambda t: 0.0))
    summary = result.summary()
    assert "No verdict: the vehicle could not be identified" in summary, summary
    assert "nothing significant is missing" not in summary, summary
    saved = result.to_json()
    assert saved["verdict"] == [] and "identified" in saved["no_model_reason"]
