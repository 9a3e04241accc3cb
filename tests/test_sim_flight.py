"""Closed-loop flights: plant + sensors + firmware twin through simulator.batch.

Steady-state figures measured with seeds 0, 1, 2 (reported, asserted loosely; the LQR has
no integral action): v2 hovers 0.051 / 0.053 / 0.058 m below h_ref = 0.5 m, thesis 0.129 /
0.135 / 0.132 m below (its W is doubled). A 5.04 deg roll setpoint moves the mean roll by
2.4 / 5.4 / 3.6 deg (v2) and 5.6 / 5.3 / 7.0 deg (thesis), a 5.04 deg pitch setpoint the
mean pitch by 4.8 / 6.7 / 5.7 deg (v2) and 7.4 / 4.9 / 5.4 deg (thesis): with 1 us servo
steps and no integral action the attitude wanders by a few degrees.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadgs.effects import parse_effects
from quadgs.protocol.downlink import BasicTelemetry, FullTelemetry, LineSplitter, TelemetryParser
from quadgs.protocol.recording import read_recording
from quadgs.protocol.uplink import Var
from quadgs.simulator import firmware as fw
from quadgs.simulator.batch import TRUTH_FIELDS, Variant, simulate, simulate_many
from quadgs.simulator.commands import Command
from quadgs.simulator.params import NOMINAL
from quadgs.simulator.vehicle import SimulatedVehicle
from tests.sim_support import STICK_DOWN, STICK_MID, PlantRig, heartbeats, v2_takeoff

REST_H = NOMINAL.rest_height_m
D5_VALUE = 191  # D = (191 - 127) / 12.7 = 5.04 -> 5.04 deg
D5_RAD = math.radians(64 / 12.7)


def _window(result, name, t0, t1, source="truth"):
    data = result.truth if source == "truth" else result.telemetry
    mask = (result.t_s >= t0) & (result.t_s < t1)
    return data[name][mask]


@pytest.fixture(scope="module")
def v2_flight():
    # Take off at 1.5 s, roll +5 deg at 12-20 s, pitch packet +5 deg (theta_ref -5 deg) at
    # 24-32 s, link lost at 40 s: the failsafe must land it.
    cmds = [
        *v2_takeoff(link_until_s=40.0),
        Command(12.0, int(Var.ROLL), D5_VALUE),
        Command(20.0, int(Var.ROLL), 127),
        Command(24.0, int(Var.PITCH), D5_VALUE),
        Command(32.0, int(Var.PITCH), 127),
    ]
    return simulate(cmds, 55.0, truth=True)


@pytest.fixture(scope="module")
def thesis_flight():
    # Flies from boot (65 s); roll +5 deg at 80-88 s, each roll packet followed by a pitch
    # packet one tick later (the missing `break` sets theta_ref too); pitch packet +5 deg
    # at 92-100 s; stick down at 104 s: the landing.
    cmds = [
        Command(80.0, int(Var.ROLL), D5_VALUE),
        Command(80.02, int(Var.PITCH), 127),
        Command(88.0, int(Var.ROLL), 127),
        Command(88.02, int(Var.PITCH), 127),
        Command(92.0, int(Var.PITCH), D5_VALUE),
        Command(100.0, int(Var.PITCH), 127),
        Command(104.0, int(Var.HEIGHT), STICK_DOWN),
    ]
    return simulate(cmds, 114.0, firmware="thesis", truth=True)


def test_open_loop_from_hover_diverges():
    # Fig 7.6: held at table 6.1's trim widths, the airframe leaves hover within 2 s.
    rig = PlantRig()
    rig.x[2] = -0.5
    rig.x[13:17] = NOMINAL.hover_omega_radps
    for _ in range(100):
        rig.step((1254, 1250, 1266, 1323))
    phi, theta, _ = rig.euler
    assert max(abs(phi), abs(theta)) > 0.3


def test_v2_sits_still_while_disarmed():
    result = simulate(heartbeats(0.6, 20.0), 20.0, truth=True)
    assert (result.servo_us == 0).all()
    assert np.nanmax(result.telemetry["armed"]) == 0
    truth = result.truth
    assert np.ptp(truth["h"]) < 1e-9 and np.abs(truth["x"]).max() < 1e-9
    assert truth["h"][-1] == pytest.approx(REST_H, abs=1e-9)


def test_v2_arms_only_with_the_stick_down_then_takes_off():
    cmds = [
        Command(1.0, int(Var.MOTORS), 1),  # stick at mid: refused
        Command(3.0, int(Var.HEIGHT), STICK_DOWN),
        Command(3.5, int(Var.MOTORS), 1),
        Command(6.0, int(Var.HEIGHT), STICK_MID),
        *heartbeats(0.6, 12.0),
    ]
    result = simulate(cmds, 12.0, truth=True)
    armed = result.telemetry["armed"]
    assert np.nanmax(armed[(result.t_s > 1.0) & (result.t_s < 3.5)]) == 0
    assert (result.servo_us[(result.t_s > 1.0) & (result.t_s < 3.5)] == 0).all()
    assert armed[result.t_s > 3.6].min() == 1
    assert _window(result, "h", 3.6, 6.0).max() < 0.1  # armed, stick down: stays down
    assert _window(result, "h", 6.0, 12.0).max() > 0.35


def test_v2_holds_height_and_follows_setpoints(v2_flight):
    h = _window(v2_flight, "h", 6.0, 12.0)
    error = h.mean() - 0.5
    assert abs(error) < 0.1, f"steady-state height error {error:.3f} m"
    assert h.std() < 0.05
    roll_step = (
        _window(v2_flight, "phi", 15.0, 20.0).mean() - _window(v2_flight, "phi", 6.0, 12.0).mean()
    )
    # Quantised 1 us servo steps and no integral action: the mean attitude follows a
    # setpoint step only roughly (module docstring).
    assert 0.3 * D5_RAD < roll_step < 1.5 * D5_RAD
    # A v2 roll packet leaves the pitch setpoint alone.
    assert np.nanmax(np.abs(_window(v2_flight, "theta_ref", 12.0, 24.0, "telemetry"))) == 0
    theta_ref = _window(v2_flight, "theta_ref", 24.5, 32.0, "telemetry")
    assert np.nanmean(theta_ref) == pytest.approx(-D5_RAD, abs=1e-3)
    pitch_step = (
        _window(v2_flight, "theta", 27.0, 32.0).mean()
        - _window(v2_flight, "theta", 19.0, 24.0).mean()
    )
    assert 0.3 * D5_RAD < -pitch_step < 1.5 * D5_RAD


def test_link_loss_lands_a_v2_vehicle(v2_flight):
    # Last heartbeat at 39.95 s; failsafe at 41 s; h_ref 0.5 -> 0 at 0.2 m/s; cut at 0.15 m.
    assert _window(v2_flight, "z_ref", 41.5, 42.0, "telemetry").max() < 0.5
    assert v2_flight.telemetry["armed"][-1] == 0
    assert (v2_flight.servo_us[-50:] == 0).all()
    assert v2_flight.truth["h"][-1] == pytest.approx(REST_H, abs=2e-3)
    assert _window(v2_flight, "h", 35.0, 40.0).min() > 0.25  # it was flying before


def test_thesis_flies_from_boot_holds_height_and_lands(thesis_flight):
    result = thesis_flight
    assert result.t_s[0] == pytest.approx(65.0)  # 55 s of calibration + 10 s ESC arming
    assert result.truth["h"][0] == pytest.approx(REST_H, abs=1e-9)
    assert result.sent_basic.all() and not result.sent_full.any()
    h = _window(result, "h", 70.0, 80.0)
    error = h.mean() - 0.5
    assert abs(error) < 0.2, f"steady-state height error {error:.3f} m"
    assert _window(result, "h", 70.0, 104.0).min() > 0.2
    roll_step = _window(result, "phi", 83, 88).mean() - _window(result, "phi", 75, 80).mean()
    assert 0.3 * D5_RAD < roll_step < 1.5 * D5_RAD
    pitch_step = _window(result, "theta", 95, 100).mean() - _window(result, "theta", 87, 92).mean()
    assert 0.3 * D5_RAD < -pitch_step < 1.5 * D5_RAD
    # Stick down at 104 s: it descends, the landing cut stops the motors, it rests.
    assert (result.servo_us[-25:] == 0).all()
    assert result.truth["h"][-1] == pytest.approx(REST_H, abs=2e-3)


def test_thesis_roll_packet_moves_the_pitch_setpoint_and_v2_does_not():
    for kind, expect_theta_ref in (("thesis", -D5_RAD), ("v2", 0.0)):
        vehicle = SimulatedVehicle(kind)
        while vehicle.ticks < 3:
            vehicle.step()
        vehicle.receive(bytes((255, int(Var.ROLL), D5_VALUE)))
        vehicle.step()
        phi_ref, theta_ref, _ = fw.firmware_setpoints(vehicle.firmware_state)
        assert phi_ref == pytest.approx(D5_RAD, abs=1e-6)
        assert theta_ref == pytest.approx(expect_theta_ref, abs=1e-6), kind


def test_kill_stops_the_motors_at_the_next_tick():
    kill_s = 8.0  # a tick instant: t0 = 0.5 s, period 0.02 s
    cmds = [*v2_takeoff(link_until_s=12.0), Command(kill_s, int(Var.MOTORS), 0)]
    result = simulate(cmds, 12.0, truth=True)
    k = int(np.flatnonzero(np.isclose(result.t_s, kill_s))[0])
    assert (result.servo_us[k - 1] > 1000).all()
    assert (result.servo_us[k:] == 0).all()
    assert result.telemetry["armed"][k] == 0
    # The rotors then spin down with the motor lag and the vehicle falls to the floor.
    assert result.truth["omega1"][k + 50] < 0.05 * result.truth["omega1"][k]
    assert result.truth["h"][-1] == pytest.approx(REST_H, abs=3e-3)


def test_landing_cut_stops_a_v2_vehicle_on_the_floor():
    cmds = [*v2_takeoff(link_until_s=25.0), Command(12.0, int(Var.HEIGHT), STICK_DOWN)]
    result = simulate(cmds, 25.0, truth=True)
    assert _window(result, "h", 8.0, 12.0).min() > 0.3
    assert result.telemetry["armed"][-1] == 0
    assert (result.servo_us[-100:] == 0).all()
    assert result.truth["h"][-1] == pytest.approx(REST_H, abs=2e-3)


def test_batch_and_live_vehicle_fly_the_same_flight_and_log_what_the_lines_say():
    cmds = v2_takeoff(link_until_s=4.0)
    result = simulate(cmds, 4.0, truth=True, profile=None)  # v2's own default: basic
    vehicle = SimulatedVehicle("v2")
    splitter, parser = LineSplitter(), TelemetryParser()
    heights, parsed = [], []
    pending = sorted(cmds, key=lambda c: c.t_s)
    while vehicle.t_s < 4.0 - 1e-9:
        while pending and pending[0].t_s <= vehicle.t_s + 1e-9:
            vehicle.receive(pending.pop(0).to_bytes())
        downlink, truth = vehicle.step()
        if vehicle.ticks and truth["t"] >= vehicle.first_tick_s:
            heights.append(truth["h"])
        parsed += [parser.parse(line) for line in splitter.feed(downlink)]
    np.testing.assert_array_equal(np.array(heights[-result.t_s.size :]), result.truth["h"])
    basic = [p for p in parsed if isinstance(p, BasicTelemetry)]
    assert len(basic) == result.t_s.size
    np.testing.assert_array_equal([b.height_m for b in basic], result.telemetry["z"])
    np.testing.assert_array_equal([b.w_mps for b in basic], result.telemetry["w"])


def test_full_profile_lines_parse_to_the_logged_values():
    cmds = [Command(0.0, int(Var.PROFILE), 1), *v2_takeoff(link_until_s=3.0)]
    result = simulate(cmds, 3.0, profile=None)
    vehicle = SimulatedVehicle("v2")
    splitter, parser = LineSplitter(), TelemetryParser()
    lines = []
    pending = sorted(cmds, key=lambda c: c.t_s)
    while vehicle.t_s < 3.0 - 1e-9:
        while pending and pending[0].t_s <= vehicle.t_s + 1e-9:
            vehicle.receive(pending.pop(0).to_bytes())
        downlink, _ = vehicle.step()
        lines += [
            p for p in map(parser.parse, splitter.feed(downlink)) if isinstance(p, FullTelemetry)
        ]
    assert len(lines) == result.t_s.size
    for name in ("t_ms", "phi", "z", "w", "p", "ax", "az", "heading", "pwm1", "z_ref"):
        np.testing.assert_array_equal([line.values[name] for line in lines], result.telemetry[name])


def test_same_seed_same_flight_other_seed_other_noise():
    cmds = v2_takeoff(link_until_s=5.0)
    a, b, c = simulate(cmds, 5.0, seed=3), simulate(cmds, 5.0, seed=3), simulate(cmds, 5.0, seed=4)
    np.testing.assert_array_equal(a.telemetry_raw, b.telemetry_raw)
    assert not np.array_equal(a.telemetry_raw, c.telemetry_raw)


def test_recording_round_trip_with_truth(tmp_path, v2_flight):
    path = tmp_path / "flight.csv"
    rows = v2_flight.write_recording(path)
    rec = read_recording(path)
    assert rows == len(rec) == v2_flight.t_s.size
    assert rec.meta["source"] == "sim" and rec.meta["firmware"] == "v2"
    assert rec.meta["seed"] == "0" and rec.meta["effects"] == "none"
    for name in ("t_ms", "phi", "z", "pwm3", "theta_ref"):
        np.testing.assert_array_equal(rec.data[name], v2_flight.telemetry[name])
    for name in TRUTH_FIELDS:
        np.testing.assert_allclose(rec.data["true_" + name], v2_flight.truth[name], rtol=1e-15)


def test_effects_reach_the_recording_meta_and_change_the_flight(tmp_path):
    cmds = v2_takeoff(link_until_s=12.0)
    heavy = simulate(cmds, 12.0, effects=parse_effects(["mass:delta_kg=0.1"]), truth=True)
    path = tmp_path / "heavy.csv"
    heavy.write_recording(path)
    assert read_recording(path).meta["effects"] == "mass:delta_kg=0.1,kg=0"
    nominal = simulate(cmds, 12.0, truth=True)
    # No integral action: a heavier vehicle hovers lower.
    assert _window(heavy, "h", 6, 12).mean() < _window(nominal, "h", 6, 12).mean() - 0.02


def test_simulate_many_matches_simulate_and_orders_variants():
    cmds = v2_takeoff(link_until_s=8.0)
    variants = [
        Variant(),
        Variant(effects=parse_effects(["mass:delta_kg=0.1"])),
        parse_effects(["ground_effect:k=1"]),
    ]
    many = simulate_many(cmds, 8.0, variants, workers=2)
    single = simulate(cmds, 8.0)
    np.testing.assert_array_equal(many[0].telemetry_raw, single.telemetry_raw)
    assert many[1].effects[0].id == "mass" and many[2].effects[0].id == "ground_effect"
    assert not np.array_equal(many[1].telemetry_raw, single.telemetry_raw)


def test_a_flight_flown_in_pieces_for_progress_is_the_same_flight(monkeypatch):
    import quadgs.simulator.batch as batch

    cmds = v2_takeoff(link_until_s=6.0)
    whole = simulate(cmds, 6.0, truth=True)
    monkeypatch.setattr(batch, "PROGRESS_CHUNK_TICKS", 37)
    done: list[int] = []
    pieces = simulate(cmds, 6.0, truth=True, progress=done.append)
    assert sum(done) == whole.t_s.size == batch.tick_count(6.0) and len(done) > 5
    np.testing.assert_array_equal(pieces.telemetry_raw, whole.telemetry_raw)
    np.testing.assert_array_equal(pieces.state, whole.state)


def test_live_thesis_vehicle_prints_its_status_line_then_nothing_until_65_s():
    vehicle = SimulatedVehicle("thesis")
    first, truth = vehicle.step()
    assert first == b"Calculating offset. Please wait \r\n"
    assert truth["h"] == pytest.approx(REST_H)
    quiet = b""
    while vehicle.t_s < 65.0 - 1e-9:
        quiet += vehicle.step()[0]
    assert quiet == b"" and vehicle.ticks == 0
    line, truth = vehicle.step()
    assert vehicle.ticks == 1 and truth["t"] == pytest.approx(65.0)
    assert line.endswith(b"\r\n") and line.count(b",") == 1  # height,W
