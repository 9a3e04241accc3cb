"""MCAP recordings read back with the mcap package's own reader: every channel and timestamp."""

from __future__ import annotations

import datetime as dt
import json
import math

import numpy as np
import pytest
from mcap.reader import make_reader

from quadgs.cli import main
from quadgs.groundstation.mcap_writer import MODEL_TOPICS, POSE_TOPIC, TELEMETRY_TOPIC
from quadgs.groundstation.recorder import FlightRecorder
from quadgs.protocol.recording import read_recording
from quadgs.simulator.batch import simulate
from quadgs.simulator.commands import read_commands

EXAMPLE = "quadgs/simulator/examples/v2_hover.csv"


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """16 s of the example flight (take-off, hover, roll): a quadrec/1 file."""
    from pathlib import Path

    path = tmp_path_factory.mktemp("mcap") / "hover.csv"
    commands = read_commands(Path(__file__).resolve().parents[1] / EXAMPLE)
    simulate(commands, 16.0).write_recording(path)
    return path


def started_ns(iso: str) -> int:
    when = dt.datetime.fromisoformat(iso)
    return int(when.replace(tzinfo=when.tzinfo or dt.UTC).timestamp() * 1e9)


def read_mcap(path):
    """Topic -> (schema name, [log_time ns], [decoded JSON]) and the file's metadata."""
    out: dict[str, tuple[str, list[int], list[dict]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            assert message.publish_time == message.log_time
            entry = out.setdefault(channel.topic, (schema.name, [], []))
            entry[1].append(message.log_time)
            entry[2].append(json.loads(message.data))
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return out, meta


def test_export_writes_every_row_on_its_own_time(recording, tmp_path):
    out = tmp_path / "hover.mcap"
    assert main(["export", str(recording), "--mcap", str(out)]) == 0
    rec = read_recording(recording)
    channels, meta = read_mcap(out)
    assert set(channels) == {TELEMETRY_TOPIC, POSE_TOPIC}
    assert meta["quadrec"]["format"] == "quadrec/1"
    name, times, rows = channels[TELEMETRY_TOPIC]
    assert name == "quadgs.Telemetry" and len(rows) == len(rec)
    # the vehicle's millis() in ns, row for row, on the clock of the `started` comment
    t_ns = [round(t * 1e6) for t in rec.data["t_ms"]]
    offset = started_ns(rec.meta["started"]) - t_ns[0]
    assert times == [t + offset for t in t_ns]
    for column in rec.columns:
        got = np.array([np.nan if r[column] is None else r[column] for r in rows])
        np.testing.assert_array_equal(got, rec.data[column], err_msg=column)
    name, pose_times, poses = channels[POSE_TOPIC]
    assert name == "foxglove.FrameTransform"
    finite = np.isfinite(rec.data["phi"]) & np.isfinite(rec.data["z"])
    assert pose_times == [t for t, ok in zip(times, finite, strict=True) if ok]
    assert [p["translation"]["z"] for p in poses] == list(rec.data["z"][finite])
    for pose, t_ns in zip(poses, pose_times, strict=True):
        q = pose["rotation"]
        assert math.isclose(math.hypot(q["x"], q["y"], q["z"], q["w"]), 1.0, rel_tol=1e-9)
        assert pose["timestamp"]["sec"] * 10**9 + pose["timestamp"]["nsec"] == t_ns
    # a roll to the right (phi > 0, NED) turns the left wing up: positive about forward (x)
    i = int(np.nanargmax(rec.data["phi"]))
    rolled = poses[int(np.cumsum(finite)[i]) - 1]["rotation"]
    assert rec.data["phi"][i] > 0.05 and rolled["x"] > 0.0  # right wing down: +x, forward


def test_the_models_fly_beside_the_recording(recording, tmp_path):
    analysis = tmp_path / "analysis.json"
    analysis.write_text(
        json.dumps(
            {
                "format": "quadrec-analysis/1",
                "recording": recording.name,
                "findings": [{"effect": "ground_effect", "sim_effects": ["ground_effect:k=4.0"]}],
            }
        )
    )
    out = tmp_path / "models.mcap"
    assert main(["export", str(recording), "--analysis", str(analysis), "--mcap", str(out)]) == 0
    channels, _ = read_mcap(out)
    assert set(channels) == {TELEMETRY_TOPIC, POSE_TOPIC, *MODEL_TOPICS.values()}
    _, nominal_t, nominal = channels[MODEL_TOPICS["nominal"]]
    _, fitted_t, fitted = channels[MODEL_TOPICS["fitted"]]
    recorded_t = channels[TELEMETRY_TOPIC][1]
    assert nominal_t == fitted_t and set(nominal_t) <= set(recorded_t)  # the rows' own clock
    assert len(nominal_t) > 0.9 * len(recorded_t)
    assert set(nominal[0]) == {"z", "pwm_mean"}
    # ground effect near the floor: the fitted model needs less thrust than the nominal
    nominal_pwm = np.array([m["pwm_mean"] for m in nominal], dtype=float)
    fitted_pwm = np.array([m["pwm_mean"] for m in fitted], dtype=float)
    assert np.nanmax(np.abs(nominal_pwm - fitted_pwm)) > 1.0


def test_an_analysis_of_another_recording_is_refused_in_one_line(recording, tmp_path, capsys):
    analysis = tmp_path / "other.json"
    analysis.write_text(json.dumps({"format": "quadrec-analysis/1", "recording": "x.csv"}))
    argv = ["export", str(recording), "--analysis", str(analysis), "--mcap", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not of 'hover.csv'" in err


def test_live_recording_in_mcap_holds_each_flight(tmp_path):
    meta = {"source": "sim", "vehicle": "sim", "firmware": "v2"}
    recorder = FlightRecorder(tmp_path, meta, auto=True, file_format="mcap")
    columns = ("t_ms", "armed", "phi", "theta", "psi", "z", "pwm1", "pwm2", "pwm3", "pwm4", "rx_s")
    t_ms = np.arange(100) * 20.0
    for i, t in enumerate(t_ms):
        armed = 10 <= i < 60
        pwm = 1200.0 if armed else 0.0
        row = dict.fromkeys(columns, pwm) | {"t_ms": t, "armed": float(armed), "rx_s": t / 1e3}
        row |= {"phi": 0.0, "theta": 0.0, "psi": 0.0, "z": 0.06}
        recorder.write(row, armed=armed, now_s=t / 1e3)
    recorder.close()
    (path,) = tmp_path.glob("*.mcap")
    channels, meta_out = read_mcap(path)
    _, times, rows = channels[TELEMETRY_TOPIC]
    # armed with motors running from row 10, kept from 1 s before it (every earlier row); 2 s
    # after the motors stop at row 60 (row 160) is past the end: rows 0..99
    assert [r["t_ms"] for r in rows] == list(t_ms)
    start_ns = started_ns(meta_out["quadrec"]["started"])
    assert times[0] == start_ns and np.all(np.diff(times) == 20_000_000)
