"""The dashboard's control logic without a browser: sending policy, ARM, KILL, take-over."""

from __future__ import annotations

import itertools
import math

import pytest

from quadgs.groundstation.control import (
    ARM_REPEATS,
    CENTRE_HOLD_S,
    FRAME_PERIOD_S,
    KILL_BURST,
    THESIS_PACKET_PERIOD_S,
    CommandScheduler,
    ControlArbiter,
    Sticks,
    describe_controller,
    gcs_id,
)
from quadgs.protocol.uplink import (
    MOTORS_ARM,
    MOTORS_KILL,
    PROFILE_FULL,
    Packet,
    Setpoints,
    UplinkDecoder,
    Var,
    apply_setpoint,
    height_ref_to_value,
)


def run(scheduler: CommandScheduler, t0_s: float, t1_s: float, step_s: float = 0.001):
    """Poll like the station's sender thread does; returns (time, packet) pairs."""
    out = []
    n = round((t1_s - t0_s) / step_s)
    for i in range(n + 1):
        now = round(t0_s + i * step_s, 9)
        out.extend((now, p) for p in scheduler.poll(now))
    return out


def test_v2_frames_go_out_at_20_hz_with_nothing_moving():
    s = CommandScheduler("v2")
    s.start_stream(0.0)
    sent = run(s, 0.0, 1.0)
    frames = [t for t, p in sent if p.var == Var.HEARTBEAT]
    assert len(frames) == 21  # 0.00, 0.05, ... 1.00
    assert max(b - a for a, b in itertools.pairwise(frames)) == pytest.approx(
        FRAME_PERIOD_S, abs=1.5e-3
    )
    first = [p.var for t, p in sent if t == 0.0]
    assert first == [Var.ROLL, Var.PITCH, Var.HEIGHT, Var.HEARTBEAT]
    counters = [p.value for _, p in sent if p.var == Var.HEARTBEAT]
    assert counters == list(range(21))
    assert len(b"".join(p.to_bytes() for _, p in sent)) == 21 * 12  # 240 B/s


def test_v2_sticks_reach_the_firmware_as_set():
    s = CommandScheduler("v2")
    s.set_sticks(roll_ref_rad=math.radians(4.0), pitch_ref_rad=math.radians(-6.0), height_ref_m=0.7)
    s.start_stream(0.0)
    setpoints = Setpoints()
    for p in s.poll(0.0):
        setpoints = apply_setpoint(setpoints, p, "v2")
    assert math.degrees(setpoints.roll_ref_rad) == pytest.approx(4.0, abs=0.05)
    assert math.degrees(setpoints.pitch_ref_rad) == pytest.approx(-6.0, abs=0.05)
    assert setpoints.height_ref_m == pytest.approx(0.7, abs=0.005)


def test_sticks_are_clamped_to_what_the_uplink_carries():
    s = CommandScheduler("v2")
    got = s.set_sticks(roll_ref_rad=1.0, pitch_ref_rad=-1.0, height_ref_m=3.0)
    assert got == Sticks(math.radians(10), -math.radians(10), 1.0)


def test_thesis_round_robin_one_packet_per_25_ms_and_the_glitch_lasts_one_packet():
    s = CommandScheduler("thesis")
    s.set_sticks(roll_ref_rad=math.radians(5.0), pitch_ref_rad=math.radians(2.0))
    s.start_stream(0.0)
    sent = run(s, 0.0, 0.5)
    times = [t for t, _ in sent]
    assert min(b - a for a, b in itertools.pairwise(times)) >= THESIS_PACKET_PERIOD_S - 1e-9
    assert len(times) == 21  # 0, 25, ... 500 ms
    assert [p.var for _, p in sent[:6]] == [1, 2, 3, 1, 2, 3]
    assert not any(p.var in (Var.MOTORS, Var.HEARTBEAT, Var.PROFILE) for _, p in sent)
    # The missing break: after the roll packet pitch is wrong, after the pitch packet right.
    setpoints = Setpoints()
    setpoints = apply_setpoint(setpoints, sent[0][1], "thesis")
    assert math.degrees(setpoints.pitch_ref_rad) == pytest.approx(-5.0, abs=0.05)
    setpoints = apply_setpoint(setpoints, sent[1][1], "thesis")
    assert math.degrees(setpoints.pitch_ref_rad) == pytest.approx(2.0, abs=0.05)


@pytest.mark.parametrize(
    ("firmware", "height_m", "link_up", "accepted", "reason"),
    [
        ("v2", 0.0, True, True, "ARM sent"),
        ("v2", 0.05, True, True, "ARM sent"),
        ("v2", 0.06, True, False, "lower the height stick to the bottom first: it is at 0.06 m"),
        ("v2", 0.0, False, False, "the link to the vehicle is down"),
        ("thesis", 0.0, True, False, "the thesis firmware has no ARM command"),
    ],
)
def test_arm_rules(firmware, height_m, link_up, accepted, reason):
    s = CommandScheduler(firmware)
    s.set_sticks(height_ref_m=height_m)
    decision = s.request_arm(link_up=link_up)
    assert decision.accepted is accepted
    assert decision.reason.startswith(reason)


def test_arm_rides_after_the_height_packet_of_the_next_frame():
    s = CommandScheduler("v2")
    s.start_stream(0.0)
    s.poll(0.0)
    assert s.request_arm().accepted
    frame = s.poll(FRAME_PERIOD_S)
    assert [p.var for p in frame] == [Var.ROLL, Var.PITCH, Var.HEIGHT, Var.MOTORS, Var.HEARTBEAT]
    assert frame[3].value == MOTORS_ARM
    # Repeated (a lost packet) until telemetry shows the vehicle armed, ARM_REPEATS at most.
    again = s.poll(2 * FRAME_PERIOD_S)
    assert [p.var for p in again].count(Var.MOTORS) == 1
    s.observe_telemetry(armed=True, pwm_us=(1200, 1200, 1200, 1200))
    assert Var.MOTORS not in [p.var for p in s.poll(3 * FRAME_PERIOD_S)]
    s.request_arm()
    arms = [p for _, p in run(s, 0.2, 1.0) if p.var == Var.MOTORS]
    assert len(arms) == 1 + ARM_REPEATS


def test_arm_of_a_stopped_v2_vehicle_clears_a_failsafe_landing_with_kill_first():
    # The failsafe landed the vehicle (no KILL pressed): v2 refuses ARM until a KILL.
    s = CommandScheduler("v2")
    s.start_stream(0.0)
    s.poll(0.0)
    s.observe_telemetry(armed=False, pwm_us=(0, 0, 0, 0))
    assert s.request_arm().accepted
    motors = [p.value for p in s.poll(FRAME_PERIOD_S) if p.var == Var.MOTORS]
    assert motors == [MOTORS_KILL, MOTORS_ARM]
    # Only while telemetry shows it stopped: a KILL to a flying vehicle would drop it.
    s.observe_telemetry(armed=True, pwm_us=(1200, 1200, 1200, 1200))
    s.request_arm()
    motors = [p.value for p in s.poll(2 * FRAME_PERIOD_S) if p.var == Var.MOTORS]
    assert motors == [MOTORS_ARM]


def test_while_nobody_flies_a_disarmed_vehicle_gets_the_sticks_height_once_a_second():
    s = CommandScheduler("v2")  # sticks down, no pilot: nothing streams
    stopped = (0, 0, 0, 0)
    s.observe_telemetry(False, stopped, height_ref_m=0.5, now_s=10.0)  # v2 as it boots
    assert s.poll(10.0) == [Packet(int(Var.HEIGHT), height_ref_to_value(0.0))]
    s.observe_telemetry(False, stopped, height_ref_m=0.5, now_s=10.5)  # not yet applied
    assert s.poll(10.5) == []
    s.observe_telemetry(False, stopped, height_ref_m=0.5, now_s=11.0)
    assert [p.var for p in s.poll(11.0)] == [Var.HEIGHT]
    s.observe_telemetry(False, stopped, height_ref_m=0.0, now_s=12.0)  # in agreement
    assert s.poll(12.0) == []
    # Never to an armed vehicle, and not while a pilot streams (the stream carries it).
    s.observe_telemetry(True, (1200,) * 4, height_ref_m=0.5, now_s=13.0)
    assert s.poll(13.0) == []
    s.start_stream(14.0)
    s.observe_telemetry(False, stopped, height_ref_m=0.5, now_s=14.0)
    assert [p.var for p in s.poll(14.0)].count(Var.HEIGHT) == 1  # the frame's own


def test_v2_kill_burst_then_resend_until_telemetry_shows_motors_stopped():
    s = CommandScheduler("v2")
    s.set_sticks(height_ref_m=0.6)
    s.start_stream(0.0)
    s.poll(0.0)
    burst = s.kill(0.01)
    assert burst == [Packet(int(Var.MOTORS), MOTORS_KILL)] * KILL_BURST
    assert s.sticks.height_ref_m == 0.0
    sent = run(s, 0.02, 0.3)
    kills = [t for t, p in sent if p.var == Var.MOTORS and p.value == MOTORS_KILL]
    assert len(kills) >= 5
    # A line still showing the motors running keeps the re-send going...
    s.observe_telemetry(armed=True, pwm_us=(1200, 1200, 1200, 1200))
    s.observe_telemetry(armed=None, pwm_us=None)
    assert s.kill_pending
    # ...a line showing them stopped ends it, and the kill stays latched.
    s.observe_telemetry(armed=False, pwm_us=(0, 0, 0, 0))
    assert not s.kill_pending and s.kill_confirmed and s.kill_latched
    assert not any(p.var == Var.MOTORS for _, p in run(s, 0.31, 0.6))


def test_kill_resends_even_with_no_pilot_streaming():
    s = CommandScheduler("v2")
    s.kill(0.0)
    sent = run(s, 0.0, 0.5)
    assert sum(p.var == Var.MOTORS for _, p in sent) >= 9
    assert all(p.var == Var.MOTORS for _, p in sent)


def test_kill_drops_a_queued_arm_and_arm_releases_the_kill():
    s = CommandScheduler("v2")
    s.start_stream(0.0)
    s.poll(0.0)
    s.request_arm()
    s.kill(0.01)
    frame = s.poll(FRAME_PERIOD_S)
    assert [p.value for p in frame if p.var == Var.MOTORS] == [MOTORS_KILL]
    assert s.request_arm().accepted
    assert not s.kill_latched and not s.kill_pending


def test_thesis_kill_can_only_force_the_stick_down_height():
    s = CommandScheduler("thesis")
    s.set_sticks(height_ref_m=0.8)
    s.start_stream(0.0)
    burst = s.kill(0.0)
    decoder = UplinkDecoder()
    setpoints = Setpoints(throttle_m=0.3)
    for p in decoder.feed(b"".join(p.to_bytes() for p in burst)):
        setpoints = apply_setpoint(setpoints, p, "thesis")
    assert setpoints.height_ref_m == pytest.approx(0.0, abs=1e-9)
    assert s.set_sticks(height_ref_m=0.9).height_ref_m == 0.0  # latched
    sent = run(s, 0.0, 0.3)
    assert sent[0][0] >= KILL_BURST * THESIS_PACKET_PERIOD_S - 1e-9  # burst drains first
    assert {p.value for _, p in sent if p.var == Var.HEIGHT} == {burst[0].value}
    s.release_kill()
    assert s.set_sticks(height_ref_m=0.9).height_ref_m == 0.9


def test_pilot_lost_centres_attitude_keeps_height_then_v2_goes_silent():
    s = CommandScheduler("v2")
    s.set_sticks(roll_ref_rad=0.1, pitch_ref_rad=-0.1, height_ref_m=0.6)
    s.start_stream(0.0)
    run(s, 0.0, 0.2)
    s.pilot_lost(0.2)
    assert s.sticks == Sticks(0.0, 0.0, 0.6)
    sent = run(s, 0.2, 1.5)
    assert sent and max(t for t, _ in sent) <= 0.2 + CENTRE_HOLD_S + 1e-9
    assert not s.streaming
    # so that the vehicle's failsafe (no valid packet for 1 s) takes over.


def test_pilot_lost_thesis_keeps_streaming_centred():
    s = CommandScheduler("thesis")
    s.set_sticks(roll_ref_rad=0.1, height_ref_m=0.6)
    s.start_stream(0.0)
    s.pilot_lost(0.1)
    sent = run(s, 0.1, 2.0)
    assert max(t for t, _ in sent) > 1.9
    assert s.sticks == Sticks(0.0, 0.0, 0.6)


def test_telemetry_request_respects_the_baud_rate():
    s = CommandScheduler("v2")
    refused = s.request_telemetry(PROFILE_FULL, 1, min_divider=5)
    assert not refused.accepted and "use 5 or more" in refused.reason
    assert s.request_telemetry(PROFILE_FULL, 5, min_divider=5).accepted
    sent = s.poll(0.0)  # no stream: one-offs still go out
    assert [(p.var, p.value) for p in sent] == [(Var.PROFILE, PROFILE_FULL), (Var.DIVIDER, 5)]
    assert not CommandScheduler("thesis").request_telemetry(PROFILE_FULL, 1).accepted


def test_thesis_catches_up_after_a_late_wake_up_by_one_packet_per_tick_at_most():
    s = CommandScheduler("thesis")
    s.start_stream(0.0)
    s.poll(0.0)
    assert len(s.poll(0.040)) == 1  # 15 ms late
    assert s.next_deadline_s() == pytest.approx(0.060)  # not 0.050: one tick apart
    assert s.poll(0.055) == []
    assert len(s.poll(0.060)) == 1
    assert s.next_deadline_s() == pytest.approx(0.085)  # back on the 25 ms cadence
    assert len(s.poll(1.0)) == 1  # a long stall: one packet, no burst
    assert s.next_deadline_s() == pytest.approx(1.02)


def test_a_stall_resumes_the_cadence_without_a_catch_up_burst():
    s = CommandScheduler("v2")
    s.start_stream(0.0)
    s.poll(0.0)
    assert len(s.poll(1.0)) == 4  # one frame, not twenty
    assert s.poll(1.01) == []
    assert s.next_deadline_s() == pytest.approx(1.05)


def test_arbiter_one_pilot_explicit_take_over_and_loss():
    a = ControlArbiter()
    assert a.join("tab1") and not a.join("tab2")
    assert a.may_fly("tab1") and not a.may_fly("tab2")
    assert a.take_over("tab2") == "tab1"
    assert a.may_fly("tab2") and not a.may_fly("tab1")
    assert not a.leave("tab1")
    assert a.leave("tab2") and a.holder is None
    assert a.join("tab3")


def test_unknown_firmware_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown firmware 'v3'"):
        CommandScheduler("v3")


def test_arbiter_first_to_command_takes_control_tabs_and_ground_stations_alike():
    a = ControlArbiter()
    gcs = gcs_id(255)
    assert a.claim(gcs) and a.holder == gcs  # nobody held: the ground station's ARM wins
    assert not a.claim(7) and not a.join(8)  # a tab's stick or a new tab does not
    assert a.claim(gcs)  # claiming again is harmless
    assert describe_controller(a.holder) == "MAVLink ground station 255"
    assert a.take_over(7) == gcs and describe_controller(a.holder) == "tab 7"
    assert not a.claim(gcs_id(254))  # a second ground station must ask too
    assert a.leave(7) and describe_controller(a.holder) == "nobody"
    assert a.claim(gcs_id(254)) and not a.leave(gcs)
