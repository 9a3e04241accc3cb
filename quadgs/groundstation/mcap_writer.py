"""Recordings as MCAP files that Foxglove and PlotJuggler open (docs/mcap.md).

JSON-encoded channels, each with a JSON Schema; the well-known ones carry Foxglove's schema
names and fields, so Foxglove's 3D and Log panels understand them:

| topic | schema | what |
|---|---|---|
| ``/telemetry`` | ``quadgs.Telemetry`` | every column of the row, by name (NaN as null) |
| ``/vehicle/pose`` | ``foxglove.FrameTransform`` | ``world`` -> ``vehicle``: height, attitude |
| ``/log`` | ``foxglove.Log`` | status lines (the live view only: a CSV has none) |
| ``/model/nominal``, ``/model/fitted`` | ``quadgs.ModelTrace`` | the analysis's simulations |

Frames: ``world`` is north, west, up and ``vehicle`` forward, left, up (the dashboard's scene,
converted by the one converter the page uses); the vehicle knows no horizontal position, so
it stays above the origin. Times: a row's ``t_ms`` (else ``rx_s``) on the clock of the
``started`` comment when there is one (so Foxglove shows the flight's wall time), else from
the epoch. A live file is flushed at least once a second, as the CSV recorder is.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from quadgs.groundstation.scene import euler_ned_to_viser_wxyz

TELEMETRY_TOPIC = "/telemetry"
POSE_TOPIC = "/vehicle/pose"
LOG_TOPIC = "/log"
MODEL_TOPICS = {"nominal": "/model/nominal", "fitted": "/model/fitted"}
#: A live file is flushed to disk at least this often [s].
FLUSH_PERIOD_S = 1.0

_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}
_VECTOR3 = {
    "type": "object",
    "properties": {a: {"type": "number"} for a in "xyz"},
}
_QUATERNION = {
    "type": "object",
    "properties": {a: {"type": "number"} for a in "xyzw"},
}
#: Foxglove's FrameTransform, as JSON Schema.
FRAME_TRANSFORM_SCHEMA = {
    "title": "foxglove.FrameTransform",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _VECTOR3,
        "rotation": _QUATERNION,
    },
}
#: Foxglove's Log, as JSON Schema (level: 1 debug, 2 info, 3 warning, 4 error, 5 fatal).
LOG_SCHEMA = {
    "title": "foxglove.Log",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "level": {"type": "integer"},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer"},
    },
}
LOG_INFO = 2


def _numbers_schema(title: str, names: Sequence[str]) -> dict:
    return {
        "title": title,
        "type": "object",
        "properties": {name: {"type": ["number", "null"]} for name in names},
    }


def _json(value: float) -> float | None:
    return None if math.isnan(value) or math.isinf(value) else value


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _started_ns(meta: Mapping[str, object]) -> int | None:
    started = meta.get("started")
    if not isinstance(started, str):
        return None
    try:
        when = dt.datetime.fromisoformat(started)
    except ValueError:
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=dt.UTC)
    return int(when.timestamp() * 1e9)


def telemetry_message(columns: Sequence[str], values: Mapping[str, float]) -> dict:
    """The ``/telemetry`` message of a row: every column, NaN as null."""
    return {c: _json(float(values.get(c, math.nan))) for c in columns}


def pose_message(values: Mapping[str, float], t_ns: int) -> dict | None:
    """The ``/vehicle/pose`` FrameTransform of a row, ``None`` without attitude and height."""
    angles = [float(values.get(n, math.nan)) for n in ("phi", "theta", "psi", "z")]
    if not all(math.isfinite(a) for a in angles):
        return None
    w, x, y, z = euler_ned_to_viser_wxyz(*angles[:3])
    return {
        "timestamp": _stamp(t_ns),
        "parent_frame_id": "world",
        "child_frame_id": "vehicle",
        "translation": {"x": 0.0, "y": 0.0, "z": angles[3]},
        "rotation": {"x": float(x), "y": float(y), "z": float(z), "w": float(w)},
    }


def log_message(text: str, t_ns: int, level: int = LOG_INFO) -> dict:
    """The ``/log`` message (foxglove.Log) of a status line."""
    return {
        "timestamp": _stamp(t_ns),
        "level": level,
        "message": text,
        "name": "vehicle",
        "file": "",
        "line": 0,
    }


def telemetry_schema(columns: Sequence[str]) -> dict:
    """The JSON Schema of ``/telemetry`` for these columns."""
    return _numbers_schema("quadgs.Telemetry", columns)


def row_time_s(values: Mapping[str, float]) -> float:
    """A row's time [s]: ``t_ms`` when the vehicle sent it, else the station's ``rx_s``."""
    t_ms = values.get("t_ms", math.nan)
    if not math.isnan(t_ms):
        return t_ms * 1e-3
    return values.get("rx_s", math.nan)


class McapRecordingWriter:
    """One recording as an MCAP file, row by row (the interface of ``RecordingWriter``).

    Parameters
    ----------
    path : str or Path
        The file to create.
    meta : mapping
        The recording's comments (format, source, vehicle, firmware, started, ...): written as
        MCAP metadata ``quadrec``; ``started`` also sets the clock.
    columns : sequence of str
        The row's columns; ``/telemetry`` carries all of them.
    live : bool
        Flush finished chunks to disk at least once a second (a crash loses at most that).
    """

    def __init__(
        self,
        path: str | Path,
        meta: Mapping[str, object],
        columns: Sequence[str],
        live: bool = False,
    ) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self.rows = 0
        self.live = live
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed by close()
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="quadgs")
        self._writer.add_metadata("quadrec", {str(k): str(v) for k, v in meta.items()})
        self._started_ns = _started_ns(meta)
        self._offset_ns: int | None = None
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._pose = all(c in self.columns for c in ("phi", "theta", "psi", "z"))
        self._add_channel(TELEMETRY_TOPIC, telemetry_schema(self.columns))
        if self._pose:
            self._add_channel(POSE_TOPIC, FRAME_TRANSFORM_SCHEMA)
        self._last_flush_s = time.monotonic()

    def _add_channel(self, topic: str, schema: dict) -> None:
        schema_id = self._writer.register_schema(
            name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode()
        )
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="json", schema_id=schema_id
        )
        self._sequence[topic] = 0

    def time_ns(self, t_s: float) -> int:
        """The log time [ns] of a recording time ``t_s`` [s] (the first row fixes the clock)."""
        t_ns = round(t_s * 1e9)
        if self._offset_ns is None:
            self._offset_ns = 0 if self._started_ns is None else self._started_ns - t_ns
        return max(t_ns + self._offset_ns, 0)

    def _put(self, topic: str, t_ns: int, message: dict) -> None:
        sequence = self._sequence[topic]
        self._sequence[topic] = sequence + 1
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=t_ns,
            publish_time=t_ns,
            data=json.dumps(message, separators=(",", ":")).encode(),
            sequence=sequence,
        )

    def write_row(self, values: Mapping[str, float]) -> None:
        """One telemetry row by column (missing columns are null)."""
        t_s = row_time_s(values)
        if math.isnan(t_s):
            return  # a row with no time cannot be placed on any channel
        t_ns = self.time_ns(t_s)
        self._put(TELEMETRY_TOPIC, t_ns, telemetry_message(self.columns, values))
        pose = pose_message(values, t_ns) if self._pose else None
        if pose is not None:
            self._put(POSE_TOPIC, t_ns, pose)
        self.rows += 1
        if self.live:
            self.flush_if_due()

    def write_model(self, name: str, t_s: np.ndarray, channels: Mapping[str, np.ndarray]) -> None:
        """A model's simulation of the recording (``name`` ``"nominal"`` or ``"fitted"``).

        Parameters
        ----------
        t_s : numpy.ndarray
            Recording times [s] of the samples (the rows' clock).
        channels : mapping
            Column -> values, the same length as ``t_s``.
        """
        topic = MODEL_TOPICS[name]
        if topic not in self._channels:
            self._add_channel(topic, _numbers_schema("quadgs.ModelTrace", tuple(channels)))
        for i, t in enumerate(np.asarray(t_s, dtype=float)):
            message = {c: _json(float(v[i])) for c, v in channels.items()}
            self._put(topic, self.time_ns(float(t)), message)

    def flush_if_due(self) -> None:
        """Write what is buffered to disk if it has waited :data:`FLUSH_PERIOD_S`."""
        now = time.monotonic()
        if now - self._last_flush_s >= FLUSH_PERIOD_S:
            self._last_flush_s = now
            self._writer.flush()
            self._file.flush()

    def close(self) -> None:
        """Finish the file (summary and index) and close it."""
        if self._file.closed:
            return
        self._writer.finish()
        self._file.close()
