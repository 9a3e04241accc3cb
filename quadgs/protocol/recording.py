"""The quadrec/1 recording: one CSV file per flight (RECORDING.md), plain or gzip-compressed.

Layout: ``# key: value`` comment lines (``# format: quadrec/1`` required), a header row of
column names, then one row of numbers per firmware tick.

Reading is strict where a file is ambiguous and lenient where it is not, so recordings made
by other tools load: CRLF or LF, a byte-order mark, blank lines, spaces around cells, quoted
header names, extra columns in any order, comment lines anywhere. A last line cut short by
a crash mid-write is dropped and noted in :attr:`Recording.warnings`. A missing or empty
cell, a non-number, or a row with too many cells anywhere else raises
:class:`RecordingError` naming the file, the line (1-based) and the column.

The reader makes one pass in blocks of :data:`BLOCK_ROWS` rows and never holds the file's
text: its memory is the numbers read (8 bytes a cell) and it can hand each block to a check
as it goes, so a bad line deep in a large file is refused as soon as it is reached.
A file whose name ends in ``.gz`` is written gzip-compressed; reading goes by the content.
"""

from __future__ import annotations

import gzip
import io
import os
import time
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, TextIO

import numpy as np

from quadgs.protocol.downlink import FULL_FIELDS
from quadgs.protocol.errors import RecordingError

FORMAT = "quadrec/1"
FORMAT_KEY = "format"
BASIC_COLUMNS: tuple[str, ...] = ("z", "w")
TIME_COLUMNS: tuple[str, ...] = ("t_ms", "rx_s")
TRUTH_PREFIX = "true_"
FLUSH_INTERVAL_S = 1.0
#: Rows read between two calls of a reader's ``check`` (about 0.1 s of parsing).
BLOCK_ROWS = 4096
#: Longest line [bytes] the reader takes: a full-profile row is about 130 bytes.
MAX_LINE_BYTES = 1_000_000
GZIP_MAGIC = b"\x1f\x8b"


def _format_cell(value: object) -> str:
    if type(value) is not float:
        if isinstance(value, int | np.integer):
            return str(int(value))
        value = float(value)  # type: ignore[arg-type]
    # whole numbers (t_ms, pwm) as integers; the rest in the shortest exact form
    return str(int(value)) if value.is_integer() and abs(value) < 1e15 else repr(value)


def _open_for_writing(path: Path) -> TextIO:
    if path.name.endswith(".gz"):
        # A flush of a GzipFile ends a deflate block (Z_SYNC_FLUSH): what is flushed can be
        # read back even if the station dies before the stream's end is written.
        return io.TextIOWrapper(
            gzip.GzipFile(path, "wb", compresslevel=6), encoding="utf-8", newline=""
        )
    return open(path, "w", encoding="utf-8", newline="")


class RecordingWriter:
    """Writes a quadrec/1 file row by row, flushing at least once a second.

    Parameters
    ----------
    file : str, path or text file
        Where to write. A path is created (or truncated), gzip-compressed if its name ends
        in ``.gz``; an open file is written as it is.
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
            self._file: TextIO = _open_for_writing(self.path)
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
    lines : numpy.ndarray or None
        The 1-based line number in the file of each row (``None`` for a recording that was
        not read from a file).
    """

    path: str
    meta: dict[str, str]
    columns: tuple[str, ...]
    data: dict[str, np.ndarray]
    warnings: list[str] = field(default_factory=list)
    lines: np.ndarray | None = None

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


def _open_text(path: str | os.PathLike[str], name: str) -> BinaryIO:
    """The file's bytes, decompressed when it is gzip (by its magic bytes, not its name)."""
    try:
        handle: BinaryIO = open(path, "rb")  # noqa: SIM115
    except FileNotFoundError:
        raise RecordingError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise RecordingError(f"{name}: is a directory, not a recording") from None
    except OSError as error:
        raise RecordingError(f"{name}: cannot read ({error.strerror})") from None
    try:
        magic = handle.peek(2)[:2] if hasattr(handle, "peek") else b""
    except OSError as error:
        handle.close()
        raise RecordingError(f"{name}: cannot read ({error.strerror})") from None
    if magic == GZIP_MAGIC:
        return gzip.GzipFile(fileobj=handle, mode="rb")  # type: ignore[return-value]
    return handle


RowCheck = Callable[[tuple[str, ...], np.ndarray, np.ndarray], None]


def read_recording(
    path: str | os.PathLike[str],
    strict: bool = True,
    *,
    check: RowCheck | None = None,
) -> Recording:
    """Read a quadrec/1 recording (plain or gzip-compressed) in one pass, in bounded steps.

    Parameters
    ----------
    path : str or path
        The CSV file, or the same compressed with gzip (``.csv.gz``).
    strict : bool
        If True, a file without ``# format: quadrec/1`` is refused; if False it is read and
        a warning is recorded (for CSV files made by tools that do not write comments).
    check : callable, optional
        ``check(columns, block, lines)``, called once with no rows right after the header
        and then with every :data:`BLOCK_ROWS` rows as they are read (``block`` of shape
        ``(rows, len(columns))``, ``lines`` their 1-based line numbers). It raises to stop
        the read, so that a bad file is refused at its first bad line, not after the whole
        file (the analyzer's time order and range checks).

    Returns
    -------
    Recording

    Raises
    ------
    RecordingError
        Naming the file and line: another format, no header, a bad header, an empty cell,
        a non-number, a line longer than :data:`MAX_LINE_BYTES`, a row with more cells than
        the header, or (anywhere but the last line) fewer.
    """
    name = str(path)
    with _open_text(path, name) as handle:
        try:
            return _Reader(name, strict, check).read(handle)
        except (OSError, zlib.error) as error:
            raise RecordingError(f"{name}: cannot read ({error})") from None


class _Reader:
    """The state of one pass over a file: meta, header, the rows read so far."""

    def __init__(self, name: str, strict: bool, check: RowCheck | None) -> None:
        self.name = name
        self.strict = strict
        self.check = check
        self.meta: dict[str, str] = {}
        self.warnings: list[str] = []
        self.columns: tuple[str, ...] | None = None
        self.blocks: list[np.ndarray] = []
        self.block_lines: list[np.ndarray] = []
        self.block = np.empty((0, 0))
        self.lines = np.empty(0, np.int64)
        self.filled = 0
        # A row with too few cells is an error unless it turns out to be the last line.
        self.short: tuple[int, int] | None = None

    def read(self, handle: BinaryIO) -> Recording:
        number = 0
        while True:
            try:
                raw = handle.readline(MAX_LINE_BYTES + 1)
            except EOFError:
                # A compressed file of a station that died: what was flushed is whole.
                self.warnings.append(
                    f"{self.name} line {number + 1}: the compressed stream ends here (cut "
                    "short by a crash?): read up to this line"
                )
                break
            if not raw:
                break
            number += 1
            if len(raw) > MAX_LINE_BYTES and not raw.endswith(b"\n"):
                raise RecordingError(
                    f"{self.name} line {number}: longer than {MAX_LINE_BYTES // 1_000_000} MB "
                    "(not a recording?)"
                )
            self._line(raw, number, ends=raw.endswith(b"\n"))
        if self.columns is None:
            raise RecordingError(f"{self.name}: no header row (the file has no column names)")
        if self.short is not None:
            line, cells = self.short
            self.warnings.append(
                f"{self.name} line {line}: last line has {cells} of {len(self.columns)} "
                "cells (cut short by a crash?): dropped"
            )
        self._flush_block()
        width = len(self.columns)
        table = np.concatenate(self.blocks) if self.blocks else np.empty((0, width))
        self.blocks.clear()
        lines = np.concatenate(self.block_lines) if self.block_lines else np.empty(0, np.int64)
        data = {col: np.ascontiguousarray(table[:, i]) for i, col in enumerate(self.columns)}
        return Recording(self.name, self.meta, self.columns, data, self.warnings, lines)

    def _line(self, raw: bytes, number: int, ends: bool) -> None:
        try:
            text = raw.decode("utf-8-sig" if number == 1 else "utf-8")
        except UnicodeDecodeError:
            raise RecordingError(f"{self.name} line {number}: not UTF-8 text") from None
        line = text.strip()
        if not line:
            return
        if self.short is not None:
            at, cells = self.short
            raise RecordingError(
                f"{self.name} line {at}: {cells} cells, the header has {len(self.columns or ())}"
            )
        if line.startswith("#"):
            key, colon, value = line[1:].partition(":")
            if colon and self.columns is None:
                self.meta[key.strip()] = value.strip()
            elif self.columns is not None:
                self.warnings.append(f"{self.name} line {number}: comment after the header ignored")
            return
        if self.columns is None:
            self._start(_header(line, self.name, number, self.meta, self.strict, self.warnings))
            return
        columns = self.columns
        cells = line.split(",")
        if '"' in line:
            cells = [_strip_cell(c) for c in cells]
        if len(cells) > len(columns):
            raise RecordingError(
                f"{self.name} line {number}: {len(cells)} cells, the header has {len(columns)}"
            )
        if len(cells) < len(columns):
            self.short = (number, len(cells))
            return
        try:
            row = _row(cells, columns, self.name, number)
        except RecordingError:
            if not ends:  # only the last line can lack its line end
                self.warnings.append(f"{self.name} line {number}: last line cut short: dropped")
                return
            raise
        if not ends:
            self.warnings.append(
                f"{self.name} line {number}: last line has no line end: kept, its last cell "
                "may be cut short"
            )
        self.block[self.filled] = row
        self.lines[self.filled] = number
        self.filled += 1
        if self.filled == BLOCK_ROWS:
            self._flush_block()

    def _start(self, columns: tuple[str, ...]) -> None:
        self.columns = columns
        self.block = np.empty((BLOCK_ROWS, len(columns)))
        self.lines = np.empty(BLOCK_ROWS, np.int64)
        if self.check is not None:
            self.check(columns, self.block[:0], self.lines[:0])

    def _flush_block(self) -> None:
        if self.filled == 0 or self.columns is None:
            return
        block = self.block[: self.filled].copy()
        lines = self.lines[: self.filled].copy()
        self.filled = 0
        if self.check is not None:
            self.check(self.columns, block, lines)
        self.blocks.append(block)
        self.block_lines.append(lines)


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
