"""Imported logs in the dashboard's Record and Analyze tabs (without a browser): listed by
the recorder, replayed into the page's columns with scrub, and the Analyze panel's verdict."""

from __future__ import annotations

import numpy as np
import pytest
from import_support import HOVER_M, height_m, roll_deg, write_bin_flight
from reallogs_support import REALLOGS

from quadgs.groundstation.analyze_panel import Snapshot, verdict_markdown
from quadgs.groundstation.recorder import FlightRecorder
from quadgs.groundstation.replay import Replay
from quadgs.protocol.errors import RecordingError


def test_recorder_lists_imported_logs(tmp_path):
    write_bin_flight(tmp_path / "apm.bin")
    (tmp_path / "notes.txt").write_text("not a log\n")
    if REALLOGS is not None:
        (tmp_path / "px4.ulg").symlink_to(REALLOGS / "px4/esc_status_log.ulg")
    recorder = FlightRecorder(tmp_path, meta={})
    infos = {i.path.name: i for i in recorder.recordings()}
    assert "notes.txt" not in infos
    assert infos["apm.bin"].problem is None
    assert infos["apm.bin"].length_s == pytest.approx(29.98, abs=0.01)
    if REALLOGS is not None:
        assert infos["px4.ulg"].length_s == pytest.approx(43.97, abs=0.05)
    assert recorder.recordings()[0].length_s == infos[recorder.recordings()[0].path.name].length_s


def test_replay_of_an_imported_log_scrubs(tmp_path):
    replay = Replay.open(str(write_bin_flight(tmp_path / "apm.bin")))
    assert replay.duration_s == pytest.approx(29.98, abs=0.03)
    replay.seek(12.0, now_s=0.0)
    row = replay.at(now_s=0.0)
    assert row["z"] == pytest.approx(HOVER_M, abs=0.01)
    assert np.degrees(row["phi"]) == pytest.approx(roll_deg(np.array(12.0)), abs=0.1)
    assert row["pwm1"] == pytest.approx(1450.0)
    x, cols = replay.window(4.0, now_s=0.0)
    assert x[0] > 8.0 and x[-1] <= 12.0
    np.testing.assert_allclose(cols["z"], height_m(x), atol=0.05)
    assert "pwm" in replay.recording.meta and "1000 + 1000" in replay.recording.meta["pwm"]


def test_replay_of_a_damaged_log_names_it(tmp_path):
    path = write_bin_flight(tmp_path / "broken.bin")
    data = bytearray(path.read_bytes())
    data[4] = 200  # CTUN's FMT length
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match=r"broken\.bin: broken FMT"):
        Replay.open(str(path))


def test_analyze_panel_verdict_for_an_imported_log(tmp_path):
    from quadgs.analyzer.core import analyze

    path = write_bin_flight(tmp_path / "apm.bin")
    result = analyze(str(path))
    data = result.to_json()
    text = verdict_markdown(Snapshot(state="done", recording=str(path), result=data))
    assert "Verdict against the vehicle identified from the log" in text
    phases = data["diagnostics"]["import"]["phases"]
    # The barometer counts as airborne 1 m above the floor, and on down to 0.5 m while the
    # motors run (22.7 s descending; it touches down at 24 s); the take-off is traced back
    # along the climb, which leaves the floor at 5 s.
    assert 5.0 <= phases["takeoff_s"] < 6.0
    assert phases["landing_s"] == pytest.approx(22.67, abs=0.2)
    assert f"Take-off at {phases['takeoff_s']:.1f} s" in text
    # The page says the analysis's own verdict (this synthetic flight's motors share the work
    # unevenly, constant and noise-free, without rates: not enough for a finding).
    assert ("nothing significant is missing" in text) == (not data["verdict"])
    assert phases["height_source"] == "height_baro_m"
    hover = next(h for h in phases["hovers"] if h["kind"] == "hover")
    assert hover["means"]["collective_cmd"] == pytest.approx(0.45, abs=1e-6)
