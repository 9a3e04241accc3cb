"""Choose a log's reader by its content, looking through gzip, and import it.

The first bytes decide: ULog's magic, DataFlash's binary message header, a MAVLink
telemetry log's receive time and frame magic, DataFlash text's ``FMT,`` lines, a
bracket-prefixed table's ``[..] [..] [..] [..] [..]`` prefix, or a quadrec/1 recording
(which is not imported: the analyzer reads it as it is).
"""

from __future__ import annotations

import os
import re
import zlib
from pathlib import Path

from quadgs.importers.errors import LogImportError
from quadgs.importers.files import Progress, open_binary
from quadgs.importers.table import FlightTable
from quadgs.importers.tlog import is_tlog

#: ULog's file magic ("ULog" then 0x01 0x12 0x35).
ULOG_MAGIC = b"ULog\x01\x12\x35"
#: A DataFlash binary message starts with these two bytes, then the type (128 = FMT).
DATAFLASH_HEAD = b"\xa3\x95\x80"
#: Names of binary log formats (ULog, DataFlash binary; also gzip-compressed): text under
#: such a name is refused as no known log, not read as a recording.
BINARY_LOG_SUFFIXES = (".ulg", ".bin", ".tlog", ".ulg.gz", ".bin.gz", ".tlog.gz")
#: Bytes looked at to decide.
SNIFF_BYTES = 8192

_BRACKET = re.compile(rb"^\[[^\]]*\] \[[^\]]*\] \[[^\]]*\] \[[^\]]*\] \[[^\]]*\] ")

#: The formats :func:`sniff` tells apart; "quadrec" is the project's own recording.
KINDS = ("px4-ulog", "ardupilot-bin", "ardupilot-text", "mavlink-tlog", "bracket-table", "quadrec")


def sniff(path: str | os.PathLike) -> str:
    """The log's format, one of :data:`KINDS`.

    Raises
    ------
    LogImportError
        Naming the file, for a file that cannot be read or is in no format quadgs reads.
    """
    try:
        with open_binary(path) as handle:
            head = handle.read(SNIFF_BYTES)
    except FileNotFoundError:
        raise LogImportError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise LogImportError(f"{path}: is a directory, not a log") from None
    except (EOFError, OSError, zlib.error) as exc:
        raise LogImportError(f"{path}: cannot be read ({exc})") from None
    if not head:
        raise LogImportError(f"{path}: the file is empty")
    if head.startswith(ULOG_MAGIC[:4]):
        return "px4-ulog"
    if head.startswith(DATAFLASH_HEAD):
        return "ardupilot-bin"
    if is_tlog(head):
        return "mavlink-tlog"
    text = head.decode("utf-8", errors="replace").lstrip("\ufeff")
    lines = [line.strip() for line in text.splitlines()[:-1] or text.splitlines()]
    if any(line.startswith("FMT,") for line in lines[:80]):
        return "ardupilot-text"
    if any(_BRACKET.match(line.encode()) for line in lines[:5] if line):
        return "bracket-table"
    if text.startswith("# format: quadrec/") or any(
        line.split(",")[:1] == ["t_ms"] or line.startswith("rx_s,") for line in lines[:40]
    ):
        return "quadrec"
    if text.startswith("version https://git-lfs.github.com/spec/"):
        raise LogImportError(
            f"{path}: a Git LFS pointer, not the log itself: fetch the file (git lfs pull)"
        )
    shown = head[:16].hex(" ") if "\ufffd" in text[:64] else repr(text[:40])
    raise LogImportError(
        f"{path}: not a log format quadgs reads (starts {shown}); it reads PX4 ULog, ArduPilot "
        "DataFlash (.bin, text .log), bracket-prefixed tables and quadrec/1 recordings"
    )


def foreign_kind(path: str | os.PathLike) -> str | None:
    """The format of a log of another flight stack, or None for anything the project's own
    recording reader should judge (a quadrec/1 file, or text in no known log format, whose
    CSV errors that reader names precisely).

    Raises
    ------
    LogImportError
        For a binary file in no known format, an empty or unreadable file.
    """
    try:
        kind = sniff(path)
    except LogImportError as unknown:
        if not Path(path).is_file() or Path(path).stat().st_size == 0:
            raise
        if Path(path).name.lower().endswith(BINARY_LOG_SUFFIXES):
            # Text under a binary log's name (an error page saved instead of the log, a
            # Git LFS pointer) is no recording: the recording reader's column list would
            # mislead.
            raise
        with open_binary(path) as handle:
            head = handle.read(SNIFF_BYTES)
        try:
            head.decode("utf-8")
        except UnicodeDecodeError as exc:
            if exc.start < len(head) - 4:  # not just a character cut by the sniff's end
                raise unknown from None
        return None
    return None if kind == "quadrec" else kind


def import_log(path: str | os.PathLike, progress: Progress | None = None) -> FlightTable:
    """Import a hardware log of another flight stack as a flight table.

    Parameters
    ----------
    path : str or path
        The log, plain or gzip-compressed.
    progress : callable, optional
        ``progress(done, total)`` in bytes or messages, for a progress bar.

    Returns
    -------
    FlightTable

    Raises
    ------
    LogImportError
        One line naming the file and what is wrong.
    """
    kind = sniff(path)
    if kind == "px4-ulog":
        from quadgs.importers.ulog import read_ulog

        return read_ulog(path, progress)
    if kind == "ardupilot-bin":
        from quadgs.importers.dataflash_bin import read_dataflash_bin

        return read_dataflash_bin(path, progress)
    if kind == "ardupilot-text":
        from quadgs.importers.dataflash_text import read_dataflash_text

        return read_dataflash_text(path, progress)
    if kind == "mavlink-tlog":
        from quadgs.importers.tlog import read_tlog

        return read_tlog(path, progress)
    if kind == "bracket-table":
        from quadgs.importers.research import read_bracket_log

        return read_bracket_log(path, progress)
    raise LogImportError(f"{path}: a quadrec recording, not a foreign log: analyze it directly")
