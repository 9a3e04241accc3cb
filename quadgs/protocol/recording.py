"""The quadrec/1 recording: one CSV file per flight (RECORDING.md).

Layout: ``# key: value`` comment lines (``# format: quadrec/1`` required), a header row of
column names, then one row of numbers per firmware tick.

Reading is strict where a file is ambiguous and lenient where it is not, so recordings made
by other tools load: CRLF or LF, a byte-order mark, blank lines, spaces around cells, quoted
header names, extra columns in any order, comment lines anywhere. A last line cut short by
a crash mid-write is dropped and noted in :attr:`Recording.warnings`. A missing or empty
cell, a non-number, or a row with too many cells anywhere else raises
:class:`RecordingError` naming the file, the line (1-based) and the column.
"""

from __future__ import annotations

import io
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from quadgs.protocol.downlink import FULL_FIELDS
from quadgs.protocol.errors import RecordingError

FORMAT = "quadrec/1"
FORMAT_KEY = "format"
BASIC_COLUMNS: tuple[str, ...] = ("z", "w")
TIME_COLUMNS: tuple[str, ...] = ("t_ms", "rx_s")
TRUTH_PREFIX = "true_"
FLUSH_INTERVAL_S = 1.0


def _format_cell(value: object) -> str:
    if type(value) is not float:
        if isinstance(value, int | np.integer):
            return str(int(value))
        value = float(value)  # type: ignore[arg-type]
    # whole numbers (t_ms, pwm) as integers; the rest in the shortest exact form
    return str(int(value)) if value.is_integer() and abs(value) < 1e15 else repr(value)


class RecordingWriter:
    """Writes a quadrec/1 file row by row, flushing at least once a second.

    Parameters
    ----------
    file : str, path or text file
        Where to write. A path is created (or truncated); an open file is written as it is.
    meta : mapping of str to object
        Comment lines, e.g. ``{"source": "zenoh", "firmware": "v2"}``; ``format`` is written
        first by the writer itself.
    columns : sequence of str
        The column names, e.g. :data:`protocol.downlink.FULL_FIELDS`.
    flush_interval_s : float
        Longest time [s] a written row waits in a buffer. A row is flushed by the next
        :meth:`write_row` after that time; a caller whose rows may stop for longer calls
        :meth:`flush_if_due` from its own clock.
    """

    def __init__(
        self,
        file: str | os.PathLike[str] | TextIO,
        meta: Mapping[str, object],
        columns: Sequence[str],
        flush_interval_s: float = FLUSH_INTERVAL_S,
    ) -> None:
        self.columns = tuple(columns)
        self._check_columns()
        if isinstance(file, str | os.PathLike):
            self.path: Path | None = Path(file)
            self._file: TextIO = open(self.path, "w", encoding="utf-8", newline="")  # noqa: SIM115
            self._owns_file = True
        else:
            self.path = None
            self._file = file
            self._owns_file = False
        self.flush_interval_s = flush_interval_s
        self.rows = 0
        self._dirty_since: float | None = None
        self._file.write(f"# {FORMAT_KEY}: {FORMAT}\n")
        for key, value in meta.items():
            self._write_comment(key, value)
        self._file.write(",".join(self.columns) + "\n")
        self.flush()

    def _check_columns(self) -> None:
        if not self.columns:
            raise RecordingError("a recording needs at least one column")
        for name in self.columns:
            if not name or any(c in name for c in ',\r\n"#') or name != name.strip():
                raise RecordingError(f"column name {name!r} cannot be written in a CSV header")
        if len(set(self.columns)) != len(self.columns):
            raise RecordingError(f"column names repeat: {', '.join(self.columns)}")

    def _write_comment(self, key: str, value: object) -> None:
        text = str(value)
        if key == FORMAT_KEY:
            if text != FORMAT:
                raise RecordingError(f"this writer writes {FORMAT}, not {text!r}")
            return
        if not key or ":" in key or any(c in key + text for c in "\r\n"):
            raise RecordingError(f"meta {key!r}: {text!r} does not fit on a '# key: value' line")
        self._file.write(f"# {key}: {text}\n")

    def write_row(self, values: Sequence[object] | Mapping[str, object]) -> None:
        """Append one row: a value per column, in order or by name."""
        if isinstance(values, np.ndarray):
            values = values.tolist()  # Python numbers format several times faster
        if isinstance(values, Mapping):
            missing = [c for c in self.columns if c not in values]
            extra = [k for k in values if k not in self.columns]
            if missing or extra:
                raise RecordingError(
                    f"row does not match the columns: missing {missing}, unknown {extra}"
                )
            cells = [values[c] for c in self.columns]
        else:
            cells = list(values)
            if len(cells) != len(self.columns):
                raise RecordingError(f"row has {len(cells)} values for {len(self.columns)} columns")
        self._file.write(",".join(_format_cell(v) for v in cells) + "\n")
        self.rows += 1
        now = time.monotonic()
        if self._dirty_since is None:
            self._dirty_since = now
        self.flush_if_due(now)

    def flush_if_due(self, now: float | None = None) -> None:
        """Flush if the oldest unflushed row is ``flush_interval_s`` old (monotonic clock)."""
        now = time.monotonic() if now is None else now
        if self._dirty_since is not None and now - self._dirty_since >= self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Push everything written so far to the operating system."""
        self._file.flush()
        self._dirty_since = None

    def close(self) -> None:
        """Flush, and close the file if the writer opened it."""
        if self._file.closed:
            return
        self.flush()
        if self._owns_file:
            self._file.close()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class Recording:
    """A recording read back.

    Attributes
    ----------
    path : str
        The file, as given.
    meta : dict of str to str
        The ``# key: value`` lines.
    columns : tuple of str
        Column names in file order.
    data : dict of str to numpy.ndarray
        One float64 array per column, one entry per row.
    warnings : list of str
        What was tolerated (a dropped last line, a missing format line with strict=False).
    """

    path: str
    meta: dict[str, str]
    columns: tuple[str, ...]
    data: dict[str, np.ndarray]
    warnings: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return 0 if not self.columns else len(self.data[self.columns[0]])

    def missing_columns(self, required: Sequence[str] = FULL_FIELDS) -> tuple[str, ...]:
        """The names of ``required`` that the recording lacks, in the order given."""
        return tuple(name for name in required if name not in self.data)

    def has_full_profile(self) -> bool:
        """True if every full-profile field of PROTOCOL.md is a column."""
        return not self.missing_columns(FULL_FIELDS)

    def has_basic_profile(self) -> bool:
        """True if ``z``, ``w`` and a time column (``t_ms`` or ``rx_s``) are there."""
        return not self.missing_columns(BASIC_COLUMNS) and any(t in self.data for t in TIME_COLUMNS)

    def analysis_columns(self) -> tuple[str, ...]:
        """Columns an analysis may read: all but the simulator's ``true_`` ground truth."""
        return tuple(c for c in self.columns if not c.startswith(TRUTH_PREFIX))


def _strip_cell(cell: str) -> str:
    cell = cell.strip()
    if len(cell) >= 2 and cell[0] == cell[-1] == '"':
        cell = cell[1:-1].strip()
    return cell


def _decode(raw: bytes, name: str) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = raw[: error.start].count(b"\n") + 1
        raise RecordingError(f"{name} line {line}: not UTF-8 text") from None


def read_recording(path: str | os.PathLike[str], strict: bool = True) -> Recording:
    """Read a quadrec/1 recording.

    Parameters
    ----------
    path : str or path
        The CSV file.
    strict : bool
        If True, a file without ``# format: quadrec/1`` is refused; if False it is read and
        a warning is recorded (for CSV files made by tools that do not write comments).

    Returns
    -------
    Recording

    Raises
    ------
    RecordingError
        Naming the file and line: another format, no header, a bad header, an empty cell,
        a non-number, a row with more cells than the header, or (anywhere but the last line)
        fewer.
    """
    name = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise RecordingError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise RecordingError(f"{name}: is a directory, not a recording") from None
    except OSError as error:
        raise RecordingError(f"{name}: cannot read ({error.strerror})") from None
    return _parse(_decode(raw, name), name, strict)


def _parse(text: str, name: str, strict: bool) -> Recording:
    lines = text.split("\n")
    ends_with_newline = text.endswith("\n")
    if ends_with_newline:
        lines.pop()
    meta: dict[str, str] = {}
    warnings: list[str] = []
    columns: tuple[str, ...] | None = None
    rows: list[list[float]] = []
    last_content = max((i for i, s in enumerate(lines) if s.strip()), default=-1)
    for index, raw_line in enumerate(lines):
        number = index + 1
        line = raw_line.rstrip("\r").strip()
        if not line:
            continue
        if line.startswith("#"):
            key, colon, value = line[1:].partition(":")
            if colon and columns is None:
                meta[key.strip()] = value.strip()
            elif columns is not None:
                warnings.append(f"{name} line {number}: comment after the header ignored")
            continue
        if columns is None:
            columns = _header(line, name, number, meta, strict, warnings)
            continue
        cells = line.split(",")
        if '"' in line:
            cells = [_strip_cell(c) for c in cells]
        is_last = index == last_content
        cut_short = is_last and not ends_with_newline
        if len(cells) > len(columns):
            raise RecordingError(
                f"{name} line {number}: {len(cells)} cells, the header has {len(columns)}"
            )
        if len(cells) < len(columns):
            if cut_short or is_last:
                warnings.append(
                    f"{name} line {number}: last line has {len(cells)} of {len(columns)} "
                    "cells (cut short by a crash?): dropped"
                )
                continue
            raise RecordingError(
                f"{name} line {number}: {len(cells)} cells, the header has {len(columns)}"
            )
        try:
            rows.append(_row(cells, columns, name, number))
        except RecordingError:
            if cut_short:
                warnings.append(f"{name} line {number}: last line cut short: dropped")
                continue
            raise
        if cut_short:
            warnings.append(
                f"{name} line {number}: last line has no line end: kept, its last cell "
                "may be cut short"
            )
    if columns is None:
        raise RecordingError(f"{name}: no header row (the file has no column names)")
    table = np.array(rows, dtype=np.float64).reshape(len(rows), len(columns))
    data = {col: table[:, i].copy() for i, col in enumerate(columns)}
    return Recording(name, meta, columns, data, warnings)


def _header(
    line: str, name: str, number: int, meta: dict[str, str], strict: bool, warnings: list[str]
) -> tuple[str, ...]:
    fmt = meta.get(FORMAT_KEY)
    if fmt is None:
        if strict:
            raise RecordingError(
                f"{name} line {number}: no '# {FORMAT_KEY}: {FORMAT}' line before the header "
                "(not a quadrec recording; read it with strict=False to try anyway)"
            )
        warnings.append(f"{name}: no '# {FORMAT_KEY}: {FORMAT}' line; read as {FORMAT}")
    elif fmt != FORMAT:
        raise RecordingError(f"{name}: format {fmt!r} is not supported (this reads {FORMAT})")
    columns = tuple(_strip_cell(c) for c in line.split(","))
    for position, col in enumerate(columns, start=1):
        if not col:
            raise RecordingError(f"{name} line {number}: header column {position} has no name")
        try:
            float(col)
        except ValueError:
            continue
        raise RecordingError(
            f"{name} line {number}: header column {position} is the number {col!r}: "
            "the header row is missing"
        )
    seen: set[str] = set()
    for col in columns:
        if col in seen:
            raise RecordingError(f"{name} line {number}: column {col!r} appears twice")
        seen.add(col)
    return columns


def _row(cells: list[str], columns: tuple[str, ...], name: str, number: int) -> list[float]:
    try:
        return [float(c) for c in cells]  # float() itself ignores surrounding spaces
    except ValueError:
        pass
    return [_number(c.strip(), name, number, col) for c, col in zip(cells, columns, strict=True)]


def _number(cell: str, name: str, number: int, column: str) -> float:
    if not cell:
        raise RecordingError(f"{name} line {number}: column {column!r}: empty cell")
    try:
        return float(cell)
    except ValueError:
        raise RecordingError(
            f"{name} line {number}: column {column!r}: {cell!r} is not a number"
        ) from None


def recording_to_string(meta: Mapping[str, object], columns: Sequence[str], rows: Sequence) -> str:
    """A whole recording as text (for tests and small tools)."""
    buffer = io.StringIO()
    writer = RecordingWriter(buffer, meta, columns)
    for row in rows:
        writer.write_row(row)
    writer.flush()
    return buffer.getvalue()
