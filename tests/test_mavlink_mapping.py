"""The pure MAVLink mapping: messages out, requests in, the climb rate, signing rules."""

from __future__ import annotations

import hashlib
import math

import pytest
from pymavlink.dialects.v20 import common as mav

from quadgs.groundstation.control import MAX_ANGLE_RAD
from quadgs.mavlink import incoming, outgoing
from quadgs.mavlink.signing import MavlinkEndpointError, check_endpoint, is_loopback, signing_key

GCS = mav.MAVLink(None, 255, 190)


def wire(message) -> mav.MAVLink_message:
    """``message`` packed by a ground station and parsed back, as the vehicle receives it."""
    parser = mav.MAVLink(None, 1, 1)
    parser.robust_parsing = True
    (parsed,) = parser.parse_buffer(message.pack(GCS))
    return parsed


def test_a_full_line_becomes_attitude_position_altitude_and_servos():
    values = dict(t_ms=1234, phi=0.1, theta=-0.2, psi=1.5, p=0.01, q=0.02, r=0.03, z=0.42)
    values.update(w=-0.1, pwm1=1100, pwm2=1200, pwm3=1300, pwm4=0)
    out = {m.get_type(): wire(m) for m in outgoing.telemetry("full", values, rx_s=99.0)}
    assert set(out) == {"ATTITUDE", "SERVO_OUTPUT_RAW", "LOCAL_POSITION_NED", "ALTITUDE"}
    att = out["ATTITUDE"]
    assert att.time_boot_ms == 1234
    assert (att.roll, att.pitch, att.yaw) == pytest.approx((0.1, -0.2, 1.5), abs=1e-6)
    assert out["LOCAL_POSITION_NED"].z == pytest.approx(-0.42)  # NED: up is negative
    assert out["LOCAL_POSITION_NED"].vz == pytest.approx(-0.1)  # w is positive down already
    assert out["ALTITUDE"].altitude_relative == pytest.approx(0.42)
    servo = out["SERVO_OUTPUT_RAW"]
    assert (servo.servo1_raw, servo.servo3_raw, servo.servo4_raw) == (1100, 1300, 0)
    basic = outgoing.telemetry("basic", {"z": 0.3, "w": 0.0}, rx_s=2.5)
    assert [m.get_type() for m in basic] == ["LOCAL_POSITION_NED", "ALTITUDE"]
    assert basic[0].time_boot_ms == 2500  # no t_ms: the station's clock


def test_heartbeat_says_armed_and_the_state():
    flag = mav.MAV_MODE_FLAG_SAFETY_ARMED
    armed = wire(outgoing.heartbeat(True, False, False, True))
    assert armed.type == mav.MAV_TYPE_QUADROTOR and armed.base_mode & flag
    assert armed.system_status == mav.MAV_STATE_ACTIVE
    idle = outgoing.heartbeat(False, False, False, True)
    assert not idle.base_mode & flag and idle.system_status == mav.MAV_STATE_STANDBY
    assert outgoing.heartbeat(True, True, False, True).system_status == mav.MAV_STATE_CRITICAL
    assert outgoing.heartbeat(None, False, False, False).system_status == mav.MAV_STATE_UNINIT


def test_long_status_text_is_chunked_and_link_errors_are_counted():
    text = "x" * 120
    chunks = [wire(m) for m in outgoing.statustext(text, text_id=7)]
    assert [c.chunk_seq for c in chunks] == [0, 1, 2] and {c.id for c in chunks} == {7}
    assert "".join(c.text for c in chunks) == text
    assert outgoing.statustext("short")[0].id == 0
    assert outgoing.sys_status(lines=90, rejected=10).drop_rate_comm == 1000  # 10 % in c%


def manual(x=0, y=0, z=500, target=1):
    return wire(mav.MAVLink_manual_control_message(target, x, y, z, 0, 0))


def command(param1, param2=0.0, command=mav.MAV_CMD_COMPONENT_ARM_DISARM, target=1):
    return wire(
        mav.MAVLink_command_long_message(target, 1, command, 0, param1, param2, 0, 0, 0, 0, 0)
    )


def test_manual_control_maps_axes_as_an_altitude_hold_mode_reads_them():
    sticks = incoming.decode(manual(x=1000, y=-500, z=1000))
    assert isinstance(sticks, incoming.Sticks) and sticks.system_id == 255
    assert sticks.pitch_ref_rad == pytest.approx(-MAX_ANGLE_RAD)  # stick forward: nose down
    assert sticks.roll_ref_rad == pytest.approx(-MAX_ANGLE_RAD / 2)
    assert sticks.climb_mps == pytest.approx(incoming.CLIMB_MAX_MPS)
    assert incoming.decode(manual(z=520)).climb_mps == 0.0  # inside the dead band: hold
    assert incoming.decode(manual(z=0)).climb_mps == pytest.approx(-incoming.CLIMB_MAX_MPS)
    unused = incoming.decode(manual(x=32767, y=32767, z=32767))
    assert (unused.roll_ref_rad, unused.pitch_ref_rad, unused.climb_mps) == (None, None, None)


def rc(ch1=0, ch2=0, ch3=0):
    return wire(mav.MAVLink_rc_channels_override_message(1, 1, ch1, ch2, ch3, 0, 0, 0, 0, 0))


def test_rc_override_channels_one_to_three():
    sticks = incoming.decode(rc(2000, 1000, 1500))
    assert sticks.roll_ref_rad == pytest.approx(MAX_ANGLE_RAD)
    assert sticks.pitch_ref_rad == pytest.approx(-MAX_ANGLE_RAD)
    assert sticks.climb_mps == 0.0
    released = incoming.decode(rc(0, 65535, 2000))
    assert released.roll_ref_rad is None and released.pitch_ref_rad is None
    assert released.climb_mps == pytest.approx(incoming.CLIMB_MAX_MPS)


def test_arm_disarm_and_forced_disarm():
    assert isinstance(incoming.decode(command(1.0)), incoming.Arm)
    assert incoming.decode(command(0.0)) == incoming.Disarm(255, 190, forced=False)
    assert incoming.decode(command(0.0, incoming.FORCE_DISARM)).forced
    other = incoming.decode(command(1.0, command=mav.MAV_CMD_NAV_TAKEOFF))
    assert isinstance(other, incoming.Unsupported) and other.command == mav.MAV_CMD_NAV_TAKEOFF


@pytest.mark.parametrize(
    ("message", "reason"),
    [
        (manual(x=1001), "MANUAL_CONTROL axis out of range"),
        (manual(z=-1), "MANUAL_CONTROL axis out of range"),
        (manual(target=2), "MANUAL_CONTROL for another system"),
        (rc(ch1=2500), "RC_CHANNELS_OVERRIDE channel out of range"),
        (command(2.0), "ARM_DISARM param1 is neither 1 (arm) nor 0 (disarm)"),
        (command(math.nan), "ARM_DISARM with a non-finite parameter"),
        (command(1.0, target=9), "COMMAND_LONG for another system"),
        (wire(mav.MAVLink_param_request_list_message(1, 1)), "PARAM_REQUEST_LIST is not handled"),
        (
            wire(mav.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3)),
            "HEARTBEAT of a non-ground-station",
        ),
    ],
)
def test_what_is_not_understood_is_ignored_with_a_stable_reason(message, reason):
    decoded = incoming.decode(message)
    assert isinstance(decoded, incoming.Ignored) and decoded.reason == reason


def test_bad_bytes_and_bad_signatures_are_ignored():
    parser = mav.MAVLink(None, 1, 1)
    parser.robust_parsing = True
    frame = bytearray(mav.MAVLink_manual_control_message(1, 0, 0, 900, 0, 0).pack(GCS))
    frame[12] ^= 0xFF  # one payload byte flipped: the CRC fails
    decoded = [incoming.decode(m) for m in parser.parse_buffer(bytes(frame)) or []]
    assert decoded and all(isinstance(d, incoming.Ignored) for d in decoded)
    assert decoded[0].reason == "bad MAVLink data"
    signed = mav.MAVLink(None, 1, 1)
    signed.robust_parsing = True
    signed.signing.secret_key = signing_key("k")
    (refused,) = signed.parse_buffer(
        mav.MAVLink_manual_control_message(1, 0, 0, 900, 0, 0).pack(GCS)
    )
    assert incoming.decode(refused).reason == "unsigned or wrongly signed message refused"


def test_climb_rate_integrates_and_input_that_stops_centres_and_holds():
    pilot = incoming.PilotInput()
    assert pilot.step(0.0, 0.3) is None  # no input yet: leave the sticks alone
    pilot.set(incoming.Sticks(255, 190, 0.05, None, incoming.CLIMB_MAX_MPS), 0.0)
    height = 0.3
    for i in range(1, 5):
        setpoints = pilot.step(i * 0.05, height)
        height = setpoints.height_ref_m
        pilot.set(incoming.Sticks(255, 190, None, None, None), i * 0.05)
    assert height == pytest.approx(0.3 + 4 * 0.05 * incoming.CLIMB_MAX_MPS)
    assert setpoints.roll_ref_rad == 0.05
    # a stall of 2 s is one bounded step, then the input is stale: centre and hold
    late = pilot.step(2.2, height)
    assert late == incoming.Setpoints(0.0, 0.0, height)
    assert pilot.step(2.25, height) is None


def test_heartbeats_report_a_silent_ground_station_once():
    beats = incoming.Heartbeats(timeout_s=3.0)
    beats.beat(255, 0.0)
    beats.beat(254, 2.0)
    assert beats.lost(2.9) == []
    assert beats.lost(3.5) == [255]
    assert beats.lost(4.0) == []
    assert beats.lost(5.5) == [254]


@pytest.mark.parametrize(
    ("endpoint", "loopback"),
    [
        ("udpout:127.0.0.1:14550", True),
        ("udpin:localhost:14550", True),
        ("tcpin:127.0.0.1:5760", True),
        ("udpin:0.0.0.0:14550", False),
        ("udpout:192.168.1.20:14550", False),
        ("tcp:gcs.example.org:5760", False),
        ("/dev/ttyUSB0,57600", False),
    ],
)
def test_which_endpoints_need_a_key(endpoint, loopback):
    assert is_loopback(endpoint) == loopback
    if loopback:
        check_endpoint(endpoint, None)
    else:
        with pytest.raises(MavlinkEndpointError, match="set a signing key"):
            check_endpoint(endpoint, None)
        check_endpoint(endpoint, b"k" * 32)


def test_keys_and_bad_endpoints():
    assert signing_key("  secret words\n") == hashlib.sha256(b"secret words").digest()
    assert signing_key("ab" * 32) == bytes([0xAB]) * 32
    with pytest.raises(MavlinkEndpointError, match="empty"):
        signing_key(" ")
    for bad in ("udp:14550", "udpout:127.0.0.1:99999", "zenoh:x"):
        with pytest.raises(MavlinkEndpointError, match="MAVLink endpoint"):
            is_loopback(bad)
