"""The station without a page, over real pyserial on a pseudo-terminal: the test is the vehicle.

What the station sends is read off the pty (with arrival times); what it receives is real
telemetry written into the pty by the protocol's own formatters.
"""

from __future__ import annotations

import os
import select
import time
from collections.abc import Callable

import numpy as np
import pytest

from quadgs.groundstation.control import CENTRE_HOLD_S, FRAME_PERIOD_S, KILL_BURST
from quadgs.groundstation.recorder import FlightRecorder
from quadgs.groundstation.station import Ring, Station, StationConfig
from quadgs.protocol.budget import divider_for_baud
from quadgs.protocol.downlink import FULL_FIELDS, format_full
from quadgs.protocol.links import LinkState, open_link
from quadgs.protocol.recording import read_recording
from quadgs.protocol.uplink import MOTORS_KILL, PROFILE_FULL, UplinkDecoder, Var


def full_line(k: int, armed: bool, pwm_us: float = 1250.0, z_m: float = 0.3) -> bytes:
    values = dict.fromkeys(FULL_FIELDS, 0.0)
    values.update(t_ms=20 * k, armed=int(armed), z=z_m, z_ref=0.5, az=9.8)
    values.update({f"pwm{i}": pwm_us if armed else 0 for i in range(1, 5)})
    return format_full(values)


class Vehicle:
    """The pty's master end, read with arrival times and decoded into packets."""

    def __init__(self, device) -> None:
        self.device = device
        self.decoder = UplinkDecoder()

    def packets(self, duration_s: float) -> list[tuple[float, object]]:
        """Everything that arrives within ``duration_s`` [s]."""
        return self.until(lambda sent: False, duration_s)

    def until(
        self, done: Callable[[list[tuple[float, object]]], bool], timeout_s: float = 5.0
    ) -> list[tuple[float, object]]:
        """Packets read until ``done(packets)`` holds, or the deadline (the caller asserts)."""
        out: list[tuple[float, object]] = []
        deadline = time.monotonic() + timeout_s
        while not done(out) and (left := deadline - time.monotonic()) > 0:
            if select.select([self.device.master_fd], [], [], left)[0]:
                now = time.monotonic()
                out.extend(
                    (now, p) for p in self.decoder.feed(os.read(self.device.master_fd, 4096))
                )
        return out


def count(var: Var, n: int) -> Callable[[list[tuple[float, object]]], bool]:
    """``until`` condition: ``n`` packets of ``var`` have arrived."""
    return lambda sent: sum(p.var == var for _, p in sent) >= n


@pytest.fixture
def station_on_pty(pty_device, tmp_path):
    made = []

    def make(firmware: str = "v2", baud: int = 115200, record: bool = False) -> Station:
        recorder = (
            FlightRecorder(tmp_path / "rec", {"source": "serial", "firmware": firmware}, auto=True)
            if record
            else None
        )
        station = Station(
            open_link(f"serial://{pty_device.path}?baud={baud}"),
            StationConfig(firmware=firmware, source="serial", baud=baud),
            recorder=recorder,
        )
        station.start()
        made.append(station)
        assert station.link.wait_for_state(LinkState.UP, 5.0)
        return station

    yield make, Vehicle(pty_device)
    for station in made:
        station.close()


def test_v2_asks_for_the_full_profile_within_the_baud_then_streams_at_20_hz(station_on_pty):
    make, vehicle = station_on_pty
    station = make(baud=9600)
    first = vehicle.packets(0.3)
    assert [(p.var, p.value) for _, p in first] == [
        (Var.PROFILE, PROFILE_FULL),
        (Var.DIVIDER, divider_for_baud(9600, "full")),
    ]
    station.pilot_present(True)
    sent = vehicle.until(count(Var.HEARTBEAT, 10))
    # Frames of VAR 1, 2, 3, 5 with a counting heartbeat; the 20 Hz period is the
    # scheduler's (test_gs_control, time passed in) and measured by bench_gs_station.py.
    frame = [Var.ROLL, Var.PITCH, Var.HEIGHT, Var.HEARTBEAT]
    assert [p.var for _, p in sent[:40]] == frame * 10
    counters = [p.value for _, p in sent if p.var == Var.HEARTBEAT]
    assert counters == list(range(counters[0], counters[0] + len(counters)))


def test_telemetry_state_rejects_and_status_lines(station_on_pty, pty_device):
    make, _ = station_on_pty
    station = make()
    bad = bytearray(full_line(1, True))
    bad[3] ^= 0x01  # a flipped bit: the checksum must catch it
    written_s = time.monotonic()
    pty_device.write(full_line(0, True) + bytes(bad) + b"Calculating offset. Please wait\r\n")
    pty_device.write(full_line(2, True))
    deadline = time.monotonic() + 3.0
    while station.status().lines < 2 and time.monotonic() < deadline:
        time.sleep(0.02)
    status = station.status()
    assert status.lines == 2 and status.armed is True and status.profile == "full"
    assert status.rejected["checksum"] == 1
    assert any("Calculating offset" in text for _, text in station.messages)
    window = station.window(5.0)
    assert list(window["t_ms"]) == [0.0, 40.0]  # the rejected line is never plotted
    # The age counts from the last line's arrival, which came after it was written.
    assert status.last_line_age_s is not None
    assert 0.0 <= status.last_line_age_s <= time.monotonic() - written_s


def test_kill_burst_then_resend_until_telemetry_shows_the_motors_stopped(
    station_on_pty, pty_device
):
    make, vehicle = station_on_pty
    station = make()
    station.pilot_present(True)
    pty_device.write(full_line(0, True))
    vehicle.until(count(Var.HEARTBEAT, 2))
    station.kill()
    # (How soon the first KILL is on the wire is measured by bench_gs_station.py.)
    sent = vehicle.until(count(Var.MOTORS, KILL_BURST + 5))
    kills = [p for _, p in sent if p.var == Var.MOTORS]
    assert all(p.value == MOTORS_KILL for p in kills)
    # The burst goes ahead of anything queued: at most the one frame already handed to the
    # device before kill() was called comes first, then the KILLs back to back ...
    first = next(i for i, (_, p) in enumerate(sent) if p.var == Var.MOTORS)
    assert first in (0, 4)
    assert [p.var for _, p in sent[first : first + KILL_BURST]] == [Var.MOTORS] * KILL_BURST
    # ... and again with every frame while telemetry shows the motors running.
    assert len(kills) >= KILL_BURST + 5
    beats_after_burst = sum(p.var == Var.HEARTBEAT for _, p in sent[first + KILL_BURST :])
    assert len(kills) - KILL_BURST >= beats_after_burst - 1
    assert station.status().kill_pending
    pty_device.write(full_line(1, False))
    deadline = time.monotonic() + 2.0
    while station.status().kill_pending and time.monotonic() < deadline:
        time.sleep(0.01)
    status = station.status()
    assert status.kill_confirmed and status.kill_latched and not status.kill_pending
    # Confirmed: at most the frame already on its way still carries one; ten frames later none.
    sent = vehicle.until(count(Var.HEARTBEAT, 10))
    second_beat = [i for i, (_, p) in enumerate(sent) if p.var == Var.HEARTBEAT][1]
    assert not any(p.var == Var.MOTORS for _, p in sent[second_beat:])


def test_pilot_lost_centres_then_falls_silent_so_the_failsafe_acts(station_on_pty):
    make, vehicle = station_on_pty
    station = make()
    station.set_sticks(roll_ref_rad=0.1, pitch_ref_rad=0.1, height_ref_m=0.6)
    station.pilot_present(True)
    vehicle.until(count(Var.HEARTBEAT, 2))
    station.pilot_present(False)
    sent = vehicle.packets(1.0)  # silence can only be seen over a while
    assert sent, "no centred frames were sent"
    # It falls silent after CENTRE_HOLD_S of frames (plus the one on the wire): a count,
    # not a time, so a slow machine cannot fail it; the timing is bench_gs_station.py's.
    frames = sum(p.var == Var.HEARTBEAT for _, p in sent)
    assert frames <= round(CENTRE_HOLD_S / FRAME_PERIOD_S) + 2, frames
    assert not vehicle.packets(0.2), "the stream went on after the centring hold"
    # After the one frame that may already have been on the wire, roll and pitch are centred.
    rolls = {p.value for _, p in sent[4:] if p.var in (Var.ROLL, Var.PITCH)}
    assert rolls == {127}
    assert {p.value for _, p in sent if p.var == Var.HEIGHT} == {
        next(p.value for _, p in sent if p.var == Var.HEIGHT)
    }
    assert station.sticks.height_ref_m == pytest.approx(0.6)


def test_thesis_gets_one_packet_per_25_ms_and_no_profile_request(station_on_pty):
    make, vehicle = station_on_pty
    station = make(firmware="thesis")
    station.pilot_present(True)
    sent = vehicle.until(lambda sent: len(sent) >= 12)
    # Round robin of VAR 1, 2, 3 and nothing else; the 25 ms spacing is the scheduler's
    # (test_gs_control), the rate on the wire bench_gs_station.py's (reads off a pty merge).
    assert len(sent) >= 12
    assert {p.var for _, p in sent} == {Var.ROLL, Var.PITCH, Var.HEIGHT}
    order = [p.var for _, p in sent[:12]]
    cycle = [Var.ROLL, Var.PITCH, Var.HEIGHT]
    start = cycle.index(order[0])
    assert order == [cycle[(start + i) % 3] for i in range(12)]


def test_record_flag_writes_the_flight_as_it_flies(station_on_pty, pty_device, tmp_path):
    make, _ = station_on_pty
    station = make(record=True)
    lines = b"".join(full_line(k, k < 40) for k in range(60))
    pty_device.write(lines)
    deadline = time.monotonic() + 3.0
    while station.status().lines < 60 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert station.status().recording is not None
    (info,) = station.recorder.recordings()
    assert info.active and info.rows == 60  # still within AFTER_DISARM_S of the disarm
    station.recorder.flush_if_due()
    station.close()
    recording = read_recording(info.path)
    assert recording.meta["source"] == "serial"
    assert len(recording) == 60 and recording.data["armed"][0] == 1.0
    assert "true_h" not in recording.columns


def test_the_ring_keeps_the_newest_rows_in_order_and_no_more():
    ring = Ring(("rx_s", "z"), capacity=5)
    assert ring.last().shape == (0, 2)
    for k in range(12):
        ring.append(np.array([float(k), 10.0 * k]))
    assert len(ring) == 5 and ring.total == 12
    np.testing.assert_array_equal(ring.last()[:, 0], [7, 8, 9, 10, 11])
    np.testing.assert_array_equal(ring.last(2)[:, 1], [100, 110])
    np.testing.assert_array_equal(ring.since(9.5)[:, 0], [10, 11])


def test_truth_rides_beside_each_telemetry_row(station_on_pty, pty_device):
    make, _ = station_on_pty
    station = make()
    station.feed_truth({"t": 1.0, "phi": 0.1, "theta": -0.2, "psi": 0.3, "h": 0.45, "w": -0.5})
    pty_device.write(full_line(0, True))
    deadline = time.monotonic() + 3.0
    while station.status().lines < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    window = station.window(5.0)
    assert window["true_h"][-1] == 0.45 and window["true_theta"][-1] == -0.2
    assert window["true_w"][-1] == -0.5
