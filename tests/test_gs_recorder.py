"""The flight recorder (quadrec/1 files, flights, the list) and replay's cursor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadgs.groundstation.recorder import (
    AFTER_DISARM_S,
    BASIC_MIN_S,
    BEFORE_ARM_S,
    FlightRecorder,
)
from quadgs.groundstation.replay import Replay
from quadgs.groundstation.station import RING_COLUMNS
from quadgs.protocol.downlink import FULL_FIELDS
from quadgs.protocol.errors import RecordingError
from quadgs.protocol.recording import read_recording

META = {"source": "sim", "vehicle": "sim", "firmware": "v2"}


def full_row(k: int, armed: bool, truth: bool = True) -> dict[str, float]:
    row = dict.fromkeys(RING_COLUMNS, math.nan)
    row.update({name: 0.0 for name in FULL_FIELDS})
    row.update(rx_s=100.0 + 0.02 * k, t_ms=20.0 * k, armed=float(armed), z=0.001 * k)
    if armed:  # armed v2 runs its motors (at least the servo base)
        row.update(pwm1=1254.0, pwm2=1250.0, pwm3=1265.0, pwm4=1322.0)
    if truth:
        row.update(true_phi=0.01, true_theta=-0.01, true_psi=0.0, true_h=0.5, true_w=0.0)
    return row


def basic_row(k: int) -> dict[str, float]:
    row = dict.fromkeys(RING_COLUMNS, math.nan)
    row.update(rx_s=50.0 + 0.02 * k, z=0.3, w=-0.01)
    return row


def test_auto_mode_records_one_file_per_flight_with_truth_columns(tmp_path):
    rec = FlightRecorder(tmp_path, META, auto=True)
    k = 0
    plan = [(False, 50), (True, 200), (False, 150), (True, 100), (False, 150)]
    for armed, n in plan:
        for _ in range(n):
            row = full_row(k, armed)
            rec.write(row, armed=armed, now_s=row["rx_s"])
            k += 1
    rec.close()
    files = sorted(tmp_path.glob("*.csv"), key=lambda p: p.stat().st_mtime)
    assert len(files) == 2
    first = read_recording(files[0])
    assert first.meta["format"] == "quadrec/1"
    assert first.meta["firmware"] == "v2" and first.meta["profile"] == "full"
    assert first.columns[: len(FULL_FIELDS)] == FULL_FIELDS
    assert "true_h" in first.columns and "rx_s" in first.columns
    # BEFORE_ARM_S before the first armed line to AFTER_DISARM_S after the motors stopped.
    before = int(np.argmax(first.data["armed"] == 1.0))
    assert abs(before - BEFORE_ARM_S / 0.02) <= 1 and first.data["armed"][0] == 0.0
    after = round(AFTER_DISARM_S / 0.02) + 1
    assert len(first) == before + 200 + after
    listing = rec.recordings()  # newest first
    assert [i.path for i in listing] == files[::-1]
    second = read_recording(files[1])
    assert abs(int(np.argmax(second.data["armed"] == 1.0)) - BEFORE_ARM_S / 0.02) <= 1
    assert [i.rows for i in listing] == [len(second), len(first)]
    assert all(not i.active for i in listing)
    assert listing[1].length_s == pytest.approx((len(first) - 1) * 0.02)


def test_manual_recording_and_a_profile_change_starts_a_new_file(tmp_path):
    rec = FlightRecorder(tmp_path, META, auto=False)
    rec.write(full_row(0, False), armed=False, now_s=0.0)
    assert not list(tmp_path.glob("*.csv"))  # not asked to record
    rec.start()
    for k in range(10):
        rec.write(full_row(k, False, truth=False), armed=False, now_s=0.0)
    live = rec.recordings()
    assert len(live) == 1 and live[0].active and live[0].rows == 10
    assert live[0].length_s == pytest.approx(9 * 0.02)
    for k in range(5):
        rec.write(basic_row(k), armed=None, now_s=0.0)
    closed = rec.stop()
    files = sorted(tmp_path.glob("*.csv"))
    assert len(files) == 2 and closed in files
    kinds = {read_recording(f).meta["profile"]: read_recording(f) for f in files}
    assert kinds["basic"].columns == ("rx_s", "z", "w")
    assert "true_h" not in kinds["full"].columns
    assert len(kinds["basic"]) == 5


def test_flush_reaches_the_disk_within_a_second(tmp_path):
    rec = FlightRecorder(tmp_path, META, auto=False)
    rec.start()
    rec.write(full_row(0, True), armed=True, now_s=0.0)
    path = next(tmp_path.glob("*.csv"))
    rows_on_disk = read_recording(path, strict=False)
    assert len(rows_on_disk) <= 1  # header flushed at once; the row may wait
    rec._writer._dirty_since -= 1.0  # a second has passed for the writer's clock
    rec.flush_if_due()
    assert len(read_recording(path)) == 1
    rec.close()


def test_a_broken_file_is_listed_with_its_problem(tmp_path):
    (tmp_path / "bad.csv").write_text("# format: quadrec/1\nt_ms,z\n0,zz\n")
    rec = FlightRecorder(tmp_path, META)
    (info,) = rec.recordings()
    assert math.isnan(info.length_s) and "bad.csv" in info.problem


def test_recordings_directory_that_is_a_file_is_a_clear_error(tmp_path):
    target = tmp_path / "file"
    target.write_text("x")
    with pytest.raises(RecordingError, match="cannot create the recordings directory"):
        FlightRecorder(target / "sub", META, auto=True)
    by_hand = FlightRecorder(target / "sub", META)  # nothing made until asked
    assert by_hand.recordings() == []
    with pytest.raises(RecordingError, match="cannot create the recordings directory"):
        by_hand.start()


def test_replay_plays_pauses_and_seeks(tmp_path):
    rec = FlightRecorder(tmp_path, META)
    rec.start()
    for k in range(501):  # 10 s
        rec.write(full_row(k, True), armed=True, now_s=0.0)
    rec.stop()
    replay = Replay.open(str(next(tmp_path.glob("*.csv"))))
    assert replay.duration_s == pytest.approx(10.0)
    replay.play(now_s=1000.0)
    x, cols = replay.window(2.0, now_s=1003.0)
    assert x[-1] == pytest.approx(3.0) and x[0] > 1.0
    assert cols["z"][-1] == pytest.approx(0.001 * 150)
    replay.pause(now_s=1004.0)
    assert replay.cursor_s(now_s=1010.0) == pytest.approx(4.0)
    replay.seek(8.5, now_s=1010.0)
    assert replay.at(now_s=1010.0)["t_ms"] == pytest.approx(8500.0)
    replay.seek(99.0, now_s=1010.0)
    assert replay.cursor_s(1010.0) == pytest.approx(10.0)
    replay.play(now_s=1011.0)  # at the end: starts again
    assert replay.cursor_s(1011.5) == pytest.approx(0.5)
    assert np.all(np.diff(replay.window(10.0, 1011.5)[0]) > 0)


def test_replay_refuses_a_recording_without_time(tmp_path):
    path = tmp_path / "no_time.csv"
    path.write_text("# format: quadrec/1\nz,w\n0.1,0.0\n0.2,0.0\n")
    with pytest.raises(RecordingError, match="no t_ms or rx_s"):
        Replay.open(str(path))


def test_a_crashed_recordings_cut_last_line_still_lists_its_length(tmp_path):
    rec = FlightRecorder(tmp_path, META)
    rec.start()
    for k in range(100):
        rec.write(full_row(k, True), armed=True, now_s=0.0)
    path = rec.stop()
    with open(path, "a") as f:
        f.write("2000,1,0.0")  # the station died mid-line
    (info,) = FlightRecorder(tmp_path, META).recordings()
    assert info.rows == 100 and info.length_s == pytest.approx(99 * 0.02)
    assert info.problem is None


def _feed(rec, plan, start=0):
    """Rows by plan: ("basic", n) lines, or (armed, motors_on, n) full lines."""
    k = start
    for step in plan:
        for _ in range(step[-1]):
            if step[0] == "basic":
                row = basic_row(k)
                row["rx_s"] = 100.0 + 0.02 * k
                rec.write(row, armed=None, now_s=row["rx_s"])
            else:
                armed, motors_on = step[0], step[1]
                row = full_row(k, armed)
                if not motors_on:
                    row.update(pwm1=0.0, pwm2=0.0, pwm3=0.0, pwm4=0.0)
                rec.write(row, armed=armed, now_s=row["rx_s"])
            k += 1
    return k


def test_links_coming_up_make_no_short_files_and_each_flight_one_file(tmp_path):
    # A v2 vehicle sends a few basic lines when the link comes up, then the full profile;
    # the link goes down and up between flights. Four flights, and one landing cut
    # (armed, motors stopped) that must end its flight like a disarm.
    rec = FlightRecorder(tmp_path, META, auto=True)
    k = 0
    for flight in range(4):
        k = _feed(rec, [("basic", 3), (False, False, 30)], k)  # link up, on the floor
        if flight == 2:
            k = _feed(rec, [(True, True, 150), (True, False, 300)], k)  # landing cut
        else:
            k = _feed(rec, [(True, True, 150), (False, False, 300)], k)
        k += 1000  # the link is down for a while
    rec.close()
    files = sorted(tmp_path.glob("*.csv"))
    assert len(files) == 4, [f.name for f in files]
    for f in files:
        flight = read_recording(f)
        assert flight.meta["profile"] == "full"
        motors = flight.data["pwm1"] > 0
        assert motors.sum() == 150
        # The little before (on the floor) and the little after (motors stopped).
        assert 0 < int(np.argmax(motors)) <= BEFORE_ARM_S / 0.02 + 1
        assert len(flight) - (int(np.argmax(motors)) + 150) == round(AFTER_DISARM_S / 0.02) + 1


def test_a_basic_link_is_recorded_whole_once_it_lasts(tmp_path):
    rec = FlightRecorder(tmp_path, META, auto=True)
    n = int(BASIC_MIN_S / 0.02) + 200
    _feed(rec, [("basic", n)])
    rec.close()
    (only,) = tmp_path.glob("*.csv")
    assert len(read_recording(only)) == n


def test_compressed_recordings_are_written_listed_and_read_after_a_crash(tmp_path):
    rec = FlightRecorder(tmp_path, META, auto=True, compress=True)
    _feed(rec, [(False, False, 100), (True, True, 250)])
    assert rec.active_name.endswith(".csv.gz")
    rec.flush_if_due()
    rec._writer.flush()  # what a second of the writer's clock does
    (path,) = tmp_path.glob("*.csv.gz")
    # The station is still writing (no gzip trailer yet), as after a crash.
    crashed = read_recording(path)
    before = int(np.argmax(crashed.data["pwm1"] > 0))
    assert abs(before - BEFORE_ARM_S / 0.02) <= 1 and len(crashed) == before + 250
    assert any("compressed stream ends" in w for w in crashed.warnings)
    _feed(rec, [(False, False, 200)], start=350)
    rec.close()
    whole = read_recording(path)
    assert whole.warnings == [] and len(whole) == before + 250 + round(AFTER_DISARM_S / 0.02) + 1
    (info,) = FlightRecorder(tmp_path, META).recordings()
    assert info.path == path and info.rows == len(whole) and info.problem is None
