"""The firmware twin (simulator/firmware.py) against the A.4 listing, MODEL.md and PROTOCOL.md."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from firmware_support import Twin, level_adc, range_count, rest_readings
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit, typeof, types

from quadgs.protocol.downlink import FULL_FIELDS
from quadgs.protocol.uplink import (
    Packet,
    Setpoints,
    UplinkDecoder,
    Var,
    apply_setpoint,
    arm_packet,
    divider_packet,
    encode,
    heartbeat_packet,
    height_ref_to_value,
    kill_packet,
    profile_packet,
    value_to_height_ref,
)
from quadgs.simulator import firmware as fw
from quadgs.simulator.params import NOMINAL

FWP = NOMINAL.firmware
STICK_DOWN = 254  # VAR 3 VALUE of h_ref = 0


def firmware_height(count: int) -> float:
    """The listing's height of a range count, in float32 as the firmware computes it."""
    f = np.float32
    s = NOMINAL.sensors
    h = (f(s.range_numerator) / (f(count) + f(s.range_count_offset)) - f(s.range_offset_cm)) / f(
        100.0
    )
    return float(h)


def armed_v2(height_m: float = NOMINAL.rest_height_m) -> Twin:
    """A v2 twin armed on the floor (stick down, ARM) and ticked once."""
    twin = Twin("v2")
    twin.tick(level_adc(height_m))
    twin.send(encode(Var.HEIGHT, STICK_DOWN) + arm_packet())
    twin.tick(level_adc(height_m))
    assert fw.firmware_armed(twin.state)
    return twin


def test_unknown_firmware_is_refused_with_its_name():
    with pytest.raises(
        fw.FirmwareError, match=r"unknown firmware 'v3': expected one of thesis, v2"
    ):
        fw.new_firmware_state("v3")
    with pytest.raises(ValueError):
        fw.boot_timeline("arduino")


# ---------------------------------------------------------------- estimator defects


def test_thesis_psi_gain_is_the_constant_0_0385():
    twin = Twin("thesis")
    q, r = FWP.process_noise[2], FWP.measurement_noise[6]
    gains = []
    for k in range(300):
        twin.tick(mag=(37 * k) % 3600)
        gains.append(fw.firmware_psi_gain(twin.state))
    assert q / (q + r) == pytest.approx(0.0385, abs=5e-5)
    np.testing.assert_allclose(gains, q / (q + r), rtol=2e-6)


def test_v2_psi_gain_settles_near_0_18_by_the_riccati_equation():
    twin = Twin("v2")
    q, r = FWP.process_noise[2], FWP.measurement_noise[6]
    gains = []
    for k in range(300):
        twin.tick(mag=(37 * k) % 3600)
        gains.append(fw.firmware_psi_gain(twin.state))
    # steady state of P2 = P + Q, P = P2 R / (P2 + R)
    p2 = (q + math.sqrt(q * q + 4.0 * q * r)) / 2.0
    assert gains[0] == pytest.approx(q / (q + r), rel=1e-5)  # P starts at 0
    assert gains[-1] == pytest.approx(p2 / (p2 + r), rel=1e-4)
    assert gains[-1] == pytest.approx(0.18, abs=0.005)
    assert np.all(np.diff(gains) >= -1e-7)


def test_thesis_first_vertical_speed_is_45_mps_and_commands_full_throttle_for_40_ms():
    twin = Twin("thesis")
    adc = level_adc(NOMINAL.rest_height_m)
    h0 = firmware_height(int(adc[6]))
    max_us = NOMINAL.motor.pwm_max_us
    twin.tick(adc)
    w_first = twin.value("w")
    assert w_first == pytest.approx((1.0 - h0) / 0.02, rel=1e-5)  # Wx starts at 1 m
    assert 45.0 < w_first < 48.0
    assert np.all(twin.servo > max_us)
    twin.tick(adc)  # no height this tick: W holds
    assert twin.value("w") == w_first
    assert np.all(twin.servo > max_us)
    twin.tick(adc)
    assert abs(twin.value("w")) < 1.0
    assert np.all(twin.servo < max_us)


@pytest.mark.parametrize(("kind", "factor"), [("v2", 1.0), ("thesis", 2.0)])
def test_vertical_speed_is_ned_and_only_the_thesis_doubles_it(kind, factor):
    twin = Twin(kind)
    climb_mps = 0.25
    h = 0.3
    twin.tick(level_adc(h))
    if kind == "v2":
        assert twin.value("w") == 0.0  # Wx starts at the first height
    speeds = []
    for k in range(60):
        h += climb_mps * 0.02
        twin.tick(level_adc(h))
        if k % 2 == 1 and k > 10:  # a tick that read the range finder
            speeds.append(twin.value("w"))
    # single readings carry the range finder's count steps (a few mm): average them
    assert np.mean(speeds) == pytest.approx(-factor * climb_mps, rel=0.03)


# ---------------------------------------------------------------- uplink decoding


def test_thesis_roll_packet_also_sets_pitch_ref_until_the_next_pitch_packet():
    twin = Twin("thesis")
    twin.send(encode(Var.ROLL, 200))
    twin.tick()
    expected = apply_setpoint(Setpoints(), Packet(Var.ROLL, 200), "thesis")
    phi_ref, theta_ref, _ = fw.firmware_setpoints(twin.state)
    assert phi_ref == pytest.approx(expected.roll_ref_rad, rel=1e-6)
    assert theta_ref == pytest.approx(expected.pitch_ref_rad, rel=1e-6)
    assert theta_ref == -phi_ref != 0.0
    assert twin.value("theta_ref") == theta_ref  # what this tick's LQR used
    twin.send(encode(Var.PITCH, 127))
    twin.tick()
    phi_after, theta_after, _ = fw.firmware_setpoints(twin.state)
    assert (phi_after, theta_after) == (phi_ref, 0.0)


def test_v2_roll_packet_leaves_pitch_ref_alone():
    twin = Twin("v2")
    twin.send(encode(Var.PITCH, 100) + encode(Var.ROLL, 200))
    twin.tick()
    phi_ref, theta_ref, _ = fw.firmware_setpoints(twin.state)
    assert phi_ref == pytest.approx(math.radians(73 / 12.7), rel=1e-6)
    assert theta_ref == pytest.approx(-math.radians(-27 / 12.7), rel=1e-6)


@pytest.mark.parametrize("value", [0, 1, 63, 126, 127, 128, 200, 241, 253, 254])
def test_v2_decodes_setpoints_as_the_protocol_says(value):
    twin = Twin("v2")
    twin.send(encode(Var.ROLL, value) + encode(Var.PITCH, value) + encode(Var.HEIGHT, value))
    twin.tick()
    sp = Setpoints()
    for var in (Var.ROLL, Var.PITCH, Var.HEIGHT):
        sp = apply_setpoint(sp, Packet(var, value), "v2")
    phi_ref, theta_ref, h_ref = fw.firmware_setpoints(twin.state)
    assert phi_ref == pytest.approx(sp.roll_ref_rad, rel=1e-6, abs=1e-7)
    assert theta_ref == pytest.approx(sp.pitch_ref_rad, rel=1e-6, abs=1e-7)
    assert h_ref == pytest.approx(value_to_height_ref(value), rel=1e-6, abs=1e-7)
    assert twin.value("z_ref") == h_ref


def test_thesis_reads_one_packet_per_tick_and_a_stray_byte_costs_a_tick():
    twin = Twin("thesis")
    twin.send(encode(Var.ROLL, 127) + encode(Var.PITCH, 127) + encode(Var.HEIGHT, 0))
    counts = []
    for _ in range(4):
        twin.tick()
        counts.append(fw.firmware_counters(twin.state)["packets"])
    assert counts == [1, 2, 3, 3]
    assert fw.firmware_setpoints(twin.state)[2] == pytest.approx(1.0)
    twin.send(b"\x07" + encode(Var.HEIGHT, STICK_DOWN))
    twin.tick()
    counters = fw.firmware_counters(twin.state)
    assert (counters["stray_bytes"], counters["packets"], counters["rx_pending"]) == (1, 3, 3)
    assert fw.firmware_setpoints(twin.state)[2] == pytest.approx(1.0)  # the tick was lost
    twin.tick()
    assert fw.firmware_setpoints(twin.state)[2] == pytest.approx(0.0, abs=1e-6)
    twin.send(b"\xff\x03")  # two bytes: ReceiveData waits for three
    twin.tick()
    assert fw.firmware_counters(twin.state)["rx_pending"] == 2


def test_v2_handles_every_complete_packet_in_the_buffer_like_the_decoder():
    rng = np.random.default_rng(7)
    pieces = []
    for _ in range(400):
        kind = rng.integers(0, 4)
        if kind == 0:
            pieces.append(bytes([int(rng.integers(0, 255))]))  # garbage
        elif kind == 1:
            pieces.append(b"\xff" * int(rng.integers(1, 3)))  # start bytes
        else:
            var = int(rng.choice([1, 2, 3, 5, 6, 9, 40]))
            pieces.append(encode(var, int(rng.integers(0, 255))))
    stream = b"".join(pieces)
    twin = Twin("v2")
    decoder = UplinkDecoder()
    sp = Setpoints()
    pos = 0
    while pos < len(stream):
        n = int(rng.integers(0, 40))
        chunk = stream[pos : pos + n]
        pos += n
        assert twin.send(chunk) == len(chunk)
        for packet in decoder.feed(chunk):
            sp = apply_setpoint(sp, packet, "v2")
        twin.tick()
        counters = fw.firmware_counters(twin.state)
        assert counters["packets"] == decoder.packets
        assert counters["stray_bytes"] == decoder.dropped_bytes
        assert counters["rx_pending"] == decoder.pending
    phi_ref, theta_ref, h_ref = fw.firmware_setpoints(twin.state)
    assert (phi_ref, theta_ref, h_ref) == pytest.approx(
        (sp.roll_ref_rad, sp.pitch_ref_rad, sp.height_ref_m), rel=1e-6, abs=1e-7
    )
    assert fw.firmware_unknown_var_count(twin.state) > 0


@settings(max_examples=60, deadline=None)
@given(
    kind=st.sampled_from(fw.FIRMWARES),
    chunks=st.lists(st.binary(max_size=60), max_size=30),
)
def test_every_uplink_byte_is_accounted_for_and_stops_mean_zero_us(kind, chunks):
    twin = Twin(kind, seed=1)
    sent = 0
    for chunk in chunks:
        sent += len(chunk)
        twin.send(chunk)
        twin.tick()
        if not fw.firmware_armed(twin.state):
            assert np.all(twin.servo == 0)
    c = fw.firmware_counters(twin.state)
    used = 3 * c["packets"] + c["stray_bytes"] + c["rx_pending"] + c["rx_overflow"]
    assert used == sent
    assert c["rx_pending"] <= (2 if kind == "v2" else fw.RX_CAPACITY)


def test_receive_ring_holds_127_bytes_and_drops_the_rest():
    twin = Twin("thesis")
    assert twin.send(encode(Var.HEARTBEAT, 1) * 70) == fw.RX_CAPACITY
    assert fw.firmware_counters(twin.state)["rx_overflow"] == 210 - fw.RX_CAPACITY
    twin.tick()  # one packet read: three places free
    assert fw.firmware_receive(twin.state, b"\x01\x02\x03\x04") == 3  # bytes work too


# ---------------------------------------------------------------- v2 protocol


def test_v2_boots_disarmed_and_refuses_arm_unless_the_stick_is_down():
    twin = Twin("v2")
    twin.tick()
    assert not fw.firmware_armed(twin.state)
    assert np.all(twin.servo == 0)
    twin.send(arm_packet())  # h_ref = 0.5 m
    twin.tick()
    assert not fw.firmware_armed(twin.state)
    # VALUE 241 is h_ref = 0.0512 m, 242 is 0.0472 m: the 0.05 m limit lies between
    twin.send(encode(Var.HEIGHT, 241) + arm_packet())
    twin.tick()
    assert not fw.firmware_armed(twin.state)
    assert np.all(twin.servo == 0)
    assert fw.firmware_counters(twin.state)["arm_refused"] == 2
    twin.send(encode(Var.HEIGHT, 242) + arm_packet())
    twin.tick()
    assert fw.firmware_armed(twin.state)
    assert np.all(twin.servo > NOMINAL.motor.pwm_min_us)
    assert twin.value("armed") == 1.0


def test_v2_kill_stops_the_motors_in_its_tick_and_latches():
    twin = armed_v2()
    twin.send(encode(Var.HEIGHT, 127))
    twin.tick()
    assert np.all(twin.servo > 0)
    twin.send(kill_packet())
    twin.tick()
    assert np.all(twin.servo == 0)
    assert fw.firmware_kill_latched(twin.state)
    for k in range(60):  # setpoints and heartbeats do not restart the motors
        twin.send(encode(Var.HEIGHT, 127) + heartbeat_packet(k))
        twin.tick()
        assert np.all(twin.servo == 0)
    twin.send(arm_packet())  # stick up: refused
    twin.tick()
    assert not fw.firmware_armed(twin.state)
    twin.send(encode(Var.HEIGHT, STICK_DOWN) + arm_packet())
    twin.tick()
    assert fw.firmware_armed(twin.state)
    assert not fw.firmware_kill_latched(twin.state)


def test_v2_heartbeat_failsafe_ramps_h_ref_down_and_lands_latched():
    twin = armed_v2()
    twin.send(encode(Var.HEIGHT, 127) + encode(Var.ROLL, 160))
    in_air = level_adc(0.5)
    for k in range(50):  # fly at 0.5 m with heartbeats every 200 ms
        if k % 10 == 0:
            twin.send(heartbeat_packet(k))
        twin.tick(in_air)
    last_packet_ms = twin.t_ms - 20 * 10
    assert fw.firmware_setpoints(twin.state)[0] != 0.0
    while not fw.firmware_failsafe_active(twin.state):
        assert twin.t_ms - 20 - last_packet_ms < FWP.failsafe_timeout_s * 1000.0
        twin.tick(in_air)
    assert twin.t_ms - 20 - last_packet_ms == round(FWP.failsafe_timeout_s * 1000.0)
    step_m = FWP.failsafe_descent_mps * FWP.period_s
    assert twin.value("z_ref") == pytest.approx(0.5 - step_m, abs=1e-6)
    assert (twin.value("phi_ref"), twin.value("theta_ref")) == (0.0, 0.0)
    refs = [twin.value("z_ref")]
    twin.send(encode(Var.HEIGHT, 0))  # the sticks are ignored meanwhile
    for _ in range(140):
        twin.tick(in_air)
        refs.append(twin.value("z_ref"))
    np.testing.assert_allclose(np.diff(refs[:100]), -step_m, atol=1e-6)
    assert refs[-1] == 0.0
    assert fw.firmware_armed(twin.state)
    twin.tick(level_adc(0.14))  # below the landing cut (the range finder is read every other tick)
    twin.tick(level_adc(0.14))
    assert np.all(twin.servo == 0)
    assert fw.firmware_landing_latched(twin.state)
    twin.send(encode(Var.HEIGHT, STICK_DOWN) + arm_packet())
    twin.tick()
    assert not fw.firmware_armed(twin.state)  # latched until KILL
    assert fw.firmware_counters(twin.state)["arm_refused"] == 1
    twin.send(kill_packet() + arm_packet())
    twin.tick()
    assert fw.firmware_armed(twin.state)
    assert not fw.firmware_failsafe_active(twin.state)
    assert not fw.firmware_landing_latched(twin.state)


def test_v2_landing_cut_latches_until_arm_and_arm_in_flight_changes_nothing():
    twin = armed_v2()
    for h in (0.1, 0.25, 0.25, 0.3, 0.3):
        twin.send(heartbeat_packet(1))
        twin.tick(level_adc(h))
    twin.send(arm_packet())  # stick still down, already armed: the cut stays armed
    twin.tick(level_adc(0.3))
    for _ in range(2):
        twin.send(heartbeat_packet(2))
        twin.tick(level_adc(0.12))
    assert not fw.firmware_armed(twin.state)
    assert fw.firmware_landing_latched(twin.state)
    twin.send(encode(Var.HEIGHT, 127) + arm_packet())  # stick up: refused
    twin.tick()
    assert not fw.firmware_armed(twin.state)
    twin.send(encode(Var.HEIGHT, STICK_DOWN) + arm_packet())
    for _ in range(4):  # on the floor at 0.066 m: the cut is disarmed again
        twin.tick()
        assert fw.firmware_armed(twin.state)
    assert not fw.firmware_landing_latched(twin.state)


def test_v2_failsafe_lands_a_vehicle_armed_on_the_floor():
    twin = armed_v2()
    for _ in range(60):
        twin.tick()
    assert fw.firmware_failsafe_active(twin.state)
    assert not fw.firmware_armed(twin.state)
    assert np.all(twin.servo == 0)


def test_v2_telemetry_profiles_header_every_5_s_and_divider():
    twin = Twin("v2")
    assert [twin.tick() for _ in range(5)] == [fw.FLAG_BASIC] * 5
    twin.send(profile_packet(1))
    flags = [twin.tick() for _ in range(600)]
    header_ticks = [k for k, f in enumerate(flags) if f & fw.FLAG_HEADER]
    assert header_ticks == [0, 250, 500]  # when selected, then every 5 s
    assert all(f & fw.FLAG_FULL and not f & fw.FLAG_BASIC for f in flags)
    assert fw.firmware_profile(twin.state) == fw.PROFILE_FULL
    twin.send(divider_packet(5))
    flags = [twin.tick() for _ in range(50)]
    assert [k for k, f in enumerate(flags) if f] == list(range(4, 50, 5))
    twin.send(encode(Var.DIVIDER, 0) + encode(Var.DIVIDER, 51) + encode(Var.PROFILE, 2))
    twin.tick()
    assert fw.firmware_divider(twin.state) == 5
    assert fw.firmware_counters(twin.state)["bad_value"] == 3
    twin.send(profile_packet(0) + encode(9, 3) + encode(200, 100))
    flags = [twin.tick() for _ in range(10)]
    assert sorted(set(flags)) == [0, fw.FLAG_BASIC]
    assert flags.count(fw.FLAG_BASIC) == 2
    assert fw.firmware_unknown_var_count(twin.state) == 2
    twin.send(profile_packet(1))  # selected again: a header with the next line
    flags = [twin.tick() for _ in range(5)]
    assert fw.FLAG_HEADER & max(flags)


def test_thesis_sends_the_basic_line_every_tick_whatever_it_is_sent():
    twin = Twin("thesis")
    twin.send(profile_packet(1) + divider_packet(5) + kill_packet() + encode(9, 1))
    assert [twin.tick() for _ in range(8)] == [fw.FLAG_BASIC] * 8
    assert fw.firmware_armed(twin.state)  # no VAR 4 in the listing
    assert fw.firmware_unknown_var_count(twin.state) == 0


# ---------------------------------------------------------------- offsets


def test_thesis_offsets_follow_the_truncating_recursion():
    readings = rest_readings(60, seed=3)
    state = fw.new_firmware_state("thesis")
    fw.firmware_calibrate(state, readings, np.zeros(60, dtype=np.int64))
    f = np.float32
    off = [0] * 6
    for row in readings:
        off = [int(f(row[c]) * f(0.9) + f(off[c]) * f(0.1)) for c in range(6)]
    np.testing.assert_array_equal(fw.firmware_offsets(state), off)
    # constant readings: the recursion climbs from 0 and stops one count short
    state = fw.new_firmware_state("thesis")
    constant = np.tile(readings[0], (60, 1))
    fw.firmware_calibrate(state, constant, np.zeros(60, dtype=np.int64))
    np.testing.assert_array_equal(fw.firmware_offsets(state), constant[0, :6] - 1)


def test_thesis_offset_bias_is_up_to_a_count_and_v2_mean_has_none():
    c_g_degps = math.degrees(NOMINAL.sensors.gyro_count_radps)
    biases = {"thesis": [], "v2": []}
    for seed in range(40):
        for kind in fw.FIRMWARES:
            n = fw.boot_timeline(kind).calibration_readings
            readings = rest_readings(n, seed)
            state = fw.new_firmware_state(kind)
            fw.firmware_calibrate(state, readings, np.zeros(n, dtype=np.int64))
            offsets = fw.firmware_offsets(state)
            biases[kind].append((readings[:, 3:6].mean(axis=0) - offsets[3:6]) * c_g_degps)
            if kind == "v2":
                sums = readings[:, :6].sum(axis=0)
                np.testing.assert_array_equal(
                    offsets, (sums.astype(np.float32) / np.float32(n)).astype(np.float64)
                )
    # in effect the last reading truncated: one count low of a reading one count off the mean
    thesis = np.array(biases["thesis"])
    assert thesis.max() <= 2.0 * c_g_degps + 0.05
    assert thesis.min() >= -1.0 * c_g_degps - 0.05
    assert 0.2 < thesis.mean() < 0.8  # deg/s
    assert thesis.std() > 0.2  # it differs from boot to boot
    assert np.abs(biases["v2"]).max() < 1e-3


# ---------------------------------------------------------------- LQR


def _hand_servo(twin: Twin, params) -> np.ndarray:
    v = {name: twin.tel[FULL_FIELDS.index(name)] for name in FULL_FIELDS}
    e = np.array(
        [
            v["w"],
            v["p"],
            v["q"],
            v["r"],
            v["z_ref"] - v["z"],
            v["phi"] - v["phi_ref"],
            v["theta"] - v["theta_ref"],
            v["psi"],
        ]
    )
    k = np.array(params.firmware.gains)
    return (np.array(params.firmware.servo_base_us) - k @ e) * v["armed"]


@pytest.mark.parametrize("kind", fw.FIRMWARES)
def test_servo_is_base_minus_gains_times_error_truncated_toward_zero(kind):
    params = dataclasses.replace(
        NOMINAL,
        firmware=dataclasses.replace(
            FWP,
            servo_base_us=(1300, 1200, 1250, 1350),
            gains=tuple(tuple(1.1 * g for g in row) for row in FWP.gains),
        ),
    )
    rng = np.random.default_rng(11)
    twin = Twin(kind, params=params)
    if kind == "v2":
        twin.send(encode(Var.HEIGHT, STICK_DOWN) + arm_packet())
    twin.send(encode(Var.ROLL, 150) + encode(Var.PITCH, 90) + encode(Var.HEIGHT, 100))
    heights = [0.066, 0.066, 0.8, 0.8, *rng.uniform(0.2, 0.7, 60)]
    negative = fractional = 0
    for h in heights:
        adc = level_adc(h)
        adc[:6] += rng.integers(-25, 26, 6)
        twin.tick(adc, mag=int(rng.integers(0, 3600)))
        hand = _hand_servo(twin, params)
        near_integer = np.abs(hand - np.round(hand)) < 1e-3
        expected = np.trunc(hand).astype(np.int64)
        ok = (twin.servo == expected) | (near_integer & (np.abs(twin.servo - expected) <= 1))
        assert ok.all(), (h, twin.servo, hand)
        negative += int((hand < -1).sum())
        fractional += int((np.abs(hand - np.round(hand)) > 0.2).sum())
    if kind == "thesis":
        assert negative > 0  # W = -37 m/s after the jump to 0.8 m: trunc, not floor
    assert fractional > 10


def test_disarmed_v2_writes_zero_microseconds():
    twin = Twin("v2")
    for h in (0.06, 0.3, 0.6):
        twin.tick(level_adc(h))
        assert np.all(twin.servo == 0)
        assert np.all(twin.tel[14:18] == 0.0)


def test_v2_idles_on_the_ground_until_the_stick_rises_or_the_height_leaves():
    twin = armed_v2()
    idle = FWP.ground_idle_us
    assert fw.firmware_on_ground(twin.state) and np.all(twin.servo == idle)  # the ARM tick
    # the stick rises: the LQR commands in this very tick
    twin.send(encode(Var.HEIGHT, height_ref_to_value(0.3)))
    twin.tick()
    assert not fw.firmware_on_ground(twin.state) and np.all(twin.servo > idle)
    twin.send(encode(Var.HEIGHT, STICK_DOWN))
    twin.tick()
    assert fw.firmware_on_ground(twin.state) and np.all(twin.servo == idle)
    # stick down but above the landing cut's height (never above 0.2 m: the cut is not armed)
    for _ in range(2):
        twin.tick(level_adc(0.17))
    assert not fw.firmware_on_ground(twin.state) and np.all(twin.servo != idle)
    twin.send(kill_packet())
    twin.tick()
    assert not fw.firmware_on_ground(twin.state) and np.all(twin.servo == 0)
    assert not fw.firmware_on_ground(Twin("thesis").state)


def test_landing_cut_arms_above_0_2_m_and_cuts_below_0_15_m():
    twin = Twin("thesis")
    for h in (0.066, 0.066, 0.14, 0.14, 0.21, 0.21, 0.16, 0.16):
        twin.tick(level_adc(h))
        assert np.all(twin.servo != 0)
    twin.tick(level_adc(0.149))
    assert np.all(twin.servo == 0)
    assert fw.firmware_landing_latched(twin.state)
    assert range_count(0.149) > range_count(0.16)


# ---------------------------------------------------------------- float32 and boot


@pytest.mark.parametrize(
    "kernel",
    ["firmware_tick", "_ekf", "_on_ground", "_failsafe", "_decode_d", "firmware_calibrate"],
)
def test_kernels_compute_in_float32_only(kernel):
    state = fw.new_firmware_state("v2")
    i64, a64 = types.int64, types.Array(types.int64, 1, "C")
    f32 = types.Array(types.float32, 1, "C")
    sigs = {
        "firmware_tick": (typeof(state), i64, a64, i64, a64, types.Array(types.float64, 1, "C")),
        "_ekf": (f32, f32, types.boolean, types.boolean),
        "_on_ground": (a64, f32, f32),
        "_failsafe": (a64, f32, f32, a64, i64),
        "_decode_d": (i64,),
        "firmware_calibrate": (typeof(state), types.Array(types.int64, 2, "C"), a64),
    }
    fresh = njit(getattr(fw, kernel).py_func)
    fresh.compile(sigs[kernel])
    typemap = fresh.overloads[fresh.signatures[0]].type_annotation.typemap
    wide = sorted(name for name, t in typemap.items() if t == types.float64)
    assert wide == []


def test_boot_timeline_of_both_firmwares():
    thesis = fw.boot_timeline("thesis")
    assert thesis.calibration_readings == FWP.thesis_offset_readings
    assert thesis.status_lines == ((0.0, "Calculating offset. Please wait "),)
    cal_end = thesis.calibration_start_s + 5000 * thesis.reading_period_s
    assert cal_end == pytest.approx(55.0)
    assert [t for t, _ in thesis.servo_writes] == pytest.approx([55.0, 60.0, 65.0])
    assert [w for _, w in thesis.servo_writes] == [(0,) * 4, (1000,) * 4, (1200,) * 4]
    assert thesis.first_tick_s == pytest.approx(65.0)
    assert thesis.reading_times_s()[-1] < cal_end
    v2 = fw.boot_timeline("v2")
    assert v2.calibration_readings == FWP.v2_offset_readings
    assert v2.servo_writes == ((0.0, (0, 0, 0, 0)),)
    assert v2.duration_s == pytest.approx(0.5)
