"""The flight recorder: telemetry rows into quadrec/1 files (``docs/recording.md``).

A file is written while the vehicle flies, through :class:`protocol.recording.RecordingWriter`,
flushed at least once a second, so a crash of the station loses at most the last second.

Two ways a recording starts:

- by hand (:meth:`FlightRecorder.start` / :meth:`FlightRecorder.stop`, the page's button);
- automatically with ``--record DIR`` (``auto=True``): a file per flight. A full-profile
  flight runs from the first line that shows the vehicle armed with a motor running to
  :data:`AFTER_DISARM_S` after the motors stopped (disarmed, killed or the landing cut),
  with the :data:`BEFORE_ARM_S` before it. A basic-profile link (which cannot say armed) is
  recorded whole once it has lasted :data:`BASIC_MIN_S`: the basic lines a v2 vehicle sends
  when the link comes up, before it switches to the full profile, make no file.

An automatic file never has fewer rows than :data:`MIN_AUTO_ROWS`: one that would is
removed when it closes. Files are ``.csv``; ``compress=True`` writes ``.csv.gz`` (gzip,
flushed as often, so what was flushed reads back after a crash).

Columns: a full-profile file has the full-profile fields, then ``rx_s`` (the station's
receive time [s]) and, for a simulated vehicle, the ``true_`` truth columns; a basic file
has ``rx_s, z, w`` (and truth). When the profile changes mid-recording a new file begins.
"""

from __future__ import annotations

import datetime as dt
import gzip
import math
import threading
import zlib
from collections import deque
from dataclasses import dataclass
from pathlib import Path

from quadgs.errors import QuadgsError
from quadgs.protocol.downlink import FULL_FIELDS
from quadgs.protocol.errors import RecordingError
from quadgs.protocol.recording import RecordingWriter, read_recording

#: Seconds recorded after telemetry first shows the motors stopped (auto mode).
AFTER_DISARM_S = 2.0
#: Seconds of telemetry before the arming kept at the start of an automatic file.
BEFORE_ARM_S = 1.0
#: A basic-profile link is recorded once its lines have lasted this long [s] (auto mode).
BASIC_MIN_S = 5.0
#: Fewer rows than this make no automatic file (a link that came up and went down).
MIN_AUTO_ROWS = 50
_PWM = ("pwm1", "pwm2", "pwm3", "pwm4")
#: The file formats a recorder writes.
FILE_FORMATS = ("csv", "mcap")
_BASIC_COLUMNS = ("rx_s", "z", "w")
_TICK_S = 0.02


@dataclass(frozen=True)
class RecordingInfo:
    """One file in the recordings list.

    Attributes
    ----------
    path : pathlib.Path
        The file.
    length_s : float
        Duration [s] of its telemetry (NaN when it could not be read).
    rows : int
        Telemetry rows.
    active : bool
        Still being written.
    problem : str or None
        Why it could not be read, for the list.
    """

    path: Path
    length_s: float
    rows: int
    active: bool
    problem: str | None = None


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0


def _scan(path: Path) -> tuple[float, int] | None:
    """Length [s] and rows of a recording from its first and last rows only.

    The list is redrawn while flying: reading every file in full (0.3 s for ten minutes of
    telemetry) would stall the page. ``None`` when the file is not a plain quadrec/1 table.
    """
    try:
        raw = path.read_bytes()
        if raw[:2] == b"\x1f\x8b":
            raw = gzip.decompress(raw)
        lines = [line for line in raw.split(b"\n") if line.strip()]
    except (OSError, EOFError, zlib.error):
        return None
    body = [line for line in lines if not line.startswith(b"#")]
    if not lines or lines[0].strip() != b"# format: quadrec/1" or not body:
        return None
    header = body[0].decode("utf-8", "replace").strip().split(",")
    rows = body[1:]
    for column, scale in (("t_ms", 1e-3), ("rx_s", 1.0)):
        if column not in header:
            continue
        i = header.index(column)
        try:
            # Both rows whole and numeric, or the full reader decides.
            ends = [[float(cell) for cell in row.split(b",")] for row in (rows[0], rows[-1])]
        except (IndexError, ValueError):
            return None
        if any(len(cells) != len(header) for cells in ends):
            return None
        return (ends[1][i] - ends[0][i]) * scale, len(rows)
    return None


def _length_s(data: dict, rows: int) -> float:
    for column, scale in (("t_ms", 1e-3), ("rx_s", 1.0)):
        values = data.get(column)
        if values is not None and len(values) > 1:
            return float(values[-1] - values[0]) * scale
    return rows * _TICK_S


class FlightRecorder:
    """Writes recordings into one directory and lists them.

    Parameters
    ----------
    directory : str or Path
        Where the files go: created at once with ``auto``, else by the first :meth:`start`.
    meta : dict
        Comment lines for every file (source, vehicle, firmware, baud); ``started`` and
        ``profile`` are added per file.
    auto : bool
        Record every flight without being asked (``--record DIR``).
    compress : bool
        Write ``.csv.gz`` files instead of ``.csv``.
    file_format : str
        ``"csv"`` (quadrec/1, what the page replays and analyzes) or ``"mcap"`` (for Foxglove
        and PlotJuggler, :mod:`groundstation.mcap_writer`); the recordings list shows CSV only.
    """

    def __init__(
        self,
        directory: str | Path,
        meta: dict[str, object],
        auto: bool = False,
        compress: bool = False,
        file_format: str = "csv",
    ) -> None:
        if file_format not in FILE_FORMATS:
            raise RecordingError(
                f"unknown recording format {file_format!r}: expected {' or '.join(FILE_FORMATS)}"
            )
        self.directory = Path(directory)
        self.meta = dict(meta)
        self.auto = auto
        self.file_format = file_format
        # MCAP compresses its own chunks; gzip applies to the CSV only.
        self.suffix = ".mcap" if file_format == "mcap" else (".csv.gz" if compress else ".csv")
        if auto:
            self._make_directory()
        self._lock = threading.Lock()
        self._writer: RecordingWriter | None = None
        self._kind: str | None = None
        self._manual = False
        self._flying = False
        self._disarmed_at_s: float | None = None
        # Rows kept before a file opens: the pre-arm second, or a basic link's first lines.
        self._pending: deque[dict[str, float]] = deque()
        self._pending_kind: str | None = None
        self._auto_file = False
        self._first: dict[str, float] = {}
        self._last: dict[str, float] = {}
        self._lengths: dict[Path, tuple[float, int, float]] = {}

    @property
    def active_name(self) -> str | None:
        """The file being written, or ``None``."""
        writer = self._writer
        return None if writer is None or writer.path is None else writer.path.name

    def _make_directory(self) -> None:
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise RecordingError(
                f"cannot create the recordings directory {self.directory}: {error.strerror}"
            ) from error

    def start(self) -> None:
        """Record from the next telemetry line until :meth:`stop`.

        Raises
        ------
        RecordingError
            The directory cannot be created.
        """
        self._make_directory()
        with self._lock:
            self._manual = True

    def stop(self) -> Path | None:
        """Stop recording; returns the file that was closed, if any."""
        with self._lock:
            self._manual = False
            self._flying = False
            return self._close()

    def follow(self, **meta: object) -> Path | None:
        """Record another vehicle from now on (the dashboard switched): one vehicle per file.

        The open file is closed and returned; a recording started by hand goes on in a new
        file whose metadata has ``meta`` (``vehicle``, ``firmware``) in place of the old.
        """
        with self._lock:
            closed = self._close()
            self._pending.clear()
            self._pending_kind = None
            self._flying = False
            self._disarmed_at_s = None
            self.meta.update(meta)
            return closed

    @property
    def recording(self) -> bool:
        """Whether rows are being written or will be from the next line."""
        return self._manual or self._writer is not None

    def write(self, row: dict[str, float], armed: bool | None, now_s: float) -> None:
        """One telemetry row (the station's ring row by column name).

        Parameters
        ----------
        row : dict
            Values by ring column; full-profile fields NaN on a basic line.
        armed : bool or None
            What the line says; ``None`` for a basic line.
        now_s : float
            The station's clock [s].
        """
        kind = "basic" if armed is None else "full"
        with self._lock:
            if self._pending_kind != kind:
                self._pending.clear()
                self._pending_kind = kind
            want = self._manual or (self.auto and self._auto_wants(kind, armed, row, now_s))
            if not want:
                self._close()
                self._keep_pending(kind, row)
                return
            if self._writer is not None and self._kind != kind:
                self._close()
            if self._writer is None:
                before = list(self._pending) if not self._manual else []
                self._open(kind, before[0] if before else row)
                for earlier in before:
                    self._write(earlier)
            self._pending.clear()
            self._write(row)

    def _write(self, row: dict[str, float]) -> None:
        writer = self._writer
        assert writer is not None
        writer.write_row({c: row.get(c, math.nan) for c in writer.columns})
        self._last = {"rx_s": row["rx_s"], "t_ms": row.get("t_ms", math.nan)}

    def _keep_pending(self, kind: str, row: dict[str, float]) -> None:
        self._pending.append(row)
        # A basic link keeps a little more than it needs, so its start is always seen.
        keep_s = BASIC_MIN_S + 1.0 if kind == "basic" else BEFORE_ARM_S
        while self._pending and row["rx_s"] - self._pending[0]["rx_s"] > keep_s:
            self._pending.popleft()

    def _auto_wants(
        self, kind: str, armed: bool | None, row: dict[str, float], now_s: float
    ) -> bool:
        if kind == "basic":
            # Recorded whole, once it has lasted: the lines before a profile switch do not.
            return self._writer is not None or (
                bool(self._pending) and now_s - self._pending[0]["rx_s"] >= BASIC_MIN_S
            )
        motors_on = any(row.get(p, 0.0) > 0.0 for p in _PWM)
        if armed and motors_on:
            self._flying = True
            self._disarmed_at_s = None
        elif self._flying:
            if self._disarmed_at_s is None:
                self._disarmed_at_s = now_s
            elif now_s - self._disarmed_at_s > AFTER_DISARM_S:
                self._flying = False
                self._disarmed_at_s = None
        return self._flying

    def _open(self, kind: str, row: dict[str, float]) -> None:
        started = dt.datetime.now(dt.UTC)
        truth = sorted(c for c, v in row.items() if c.startswith("true_") and not math.isnan(v))
        columns = (*FULL_FIELDS, "rx_s", *truth) if kind == "full" else (*_BASIC_COLUMNS, *truth)
        stem = "flight-" + started.strftime("%Y%m%d-%H%M%S")
        path = self.directory / f"{stem}{self.suffix}"
        n = 1
        while path.exists():
            n += 1
            path = self.directory / f"{stem}-{n}{self.suffix}"
        meta = {**self.meta, "started": started.isoformat(timespec="seconds"), "profile": kind}
        try:
            if self.file_format == "mcap":
                from quadgs.groundstation.mcap_writer import McapRecordingWriter

                self._writer = McapRecordingWriter(path, meta, columns, live=True)
            else:
                self._writer = RecordingWriter(path, meta, columns)
        except OSError as error:
            raise RecordingError(f"cannot write the recording {path}: {error.strerror}") from error
        self._kind = kind
        self._auto_file = not self._manual
        self._first = {"rx_s": row["rx_s"], "t_ms": row.get("t_ms", math.nan)}

    def _close(self) -> Path | None:
        writer = self._writer
        if writer is None:
            return None
        writer.close()
        self._writer = None
        self._kind = None
        if self._auto_file and writer.rows < MIN_AUTO_ROWS and writer.path is not None:
            # A link that came up and went down at once: not a flight anyone can use.
            writer.path.unlink(missing_ok=True)
            return None
        return writer.path

    def flush_if_due(self) -> None:
        """Flush the open file if a row has waited a second (call at least once a second)."""
        with self._lock:
            if self._writer is not None:
                self._writer.flush_if_due()

    def close(self) -> None:
        """Close any open file."""
        with self._lock:
            self._manual = False
            self._close()

    def recordings(self) -> list[RecordingInfo]:
        """Every ``*.csv`` and ``*.csv.gz`` in the directory and every log of another flight
        stack put there (PX4, ArduPilot, research tables; told by content), newest first."""
        with self._lock:
            active = None if self._writer is None else self._writer.path
            live = (self._first, self._last, self._writer.rows if self._writer else 0)
        out = []
        if not self.directory.is_dir():
            return []
        files = [p for p in self.directory.iterdir() if p.is_file() and not p.name.startswith(".")]
        for path in sorted(files, key=_mtime, reverse=True):
            if not path.name.endswith((".csv", ".csv.gz")):
                info = self._foreign_info(path)
                if info is not None:
                    out.append(info)
                continue
            if path == active:
                first, last, rows = live
                if not math.isnan(first.get("t_ms", math.nan)):
                    length = (last["t_ms"] - first["t_ms"]) * 1e-3
                else:
                    length = last.get("rx_s", 0.0) - first.get("rx_s", 0.0)
                out.append(RecordingInfo(path, length, rows, True))
                continue
            out.append(self._info(path))
        return out

    def _foreign_info(self, path: Path) -> RecordingInfo | None:
        """A log of another flight stack, imported once per change to learn its length;
        None for a file that is no log at all."""
        from quadgs.importers.detect import foreign_kind, import_log

        try:
            mtime = path.stat().st_mtime
        except OSError:
            return None
        cached = self._lengths.get(path)
        if cached is not None and cached[2] == mtime:
            return (
                None
                if math.isnan(cached[0]) and cached[1] < 0
                else (RecordingInfo(path, cached[0], cached[1], False))
            )
        try:
            kind = foreign_kind(path)
        except QuadgsError:
            kind = None
        if kind is None:
            self._lengths[path] = (math.nan, -1, mtime)
            return None
        try:
            table = import_log(path)
        except QuadgsError as error:
            return RecordingInfo(path, math.nan, 0, False, str(error))
        length = table.span_s[1]
        rows = max(len(s) for s in table.series.values()) if table.series else 0
        self._lengths[path] = (length, rows, mtime)
        return RecordingInfo(path, length, rows, False)

    def _info(self, path: Path) -> RecordingInfo:
        try:
            mtime = path.stat().st_mtime
        except OSError as error:
            return RecordingInfo(path, math.nan, 0, False, error.strerror)
        cached = self._lengths.get(path)
        if cached is not None and cached[2] == mtime:
            return RecordingInfo(path, cached[0], cached[1], False)
        scanned = _scan(path)
        if scanned is None:  # not the simple shape: the reader says what is wrong, or reads it
            try:
                recording = read_recording(path, strict=False)
            except (RecordingError, OSError) as error:
                return RecordingInfo(path, math.nan, 0, False, str(error))
            scanned = (_length_s(recording.data, len(recording)), len(recording))
        length, rows = scanned
        self._lengths[path] = (length, rows, mtime)
        return RecordingInfo(path, length, rows, False)
