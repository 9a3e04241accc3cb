"""ArduPilot DataFlash text logs (``.log``), read by their own FMT lines.

The text logs of 2013-2014 (ArduCopter 3.0-3.1 on an APM 2) carry no time in most messages.
Times are rebuilt, in this order of preference:

1. a boot clock in the rows themselves (``TimeUS``, or ``TimeMS`` outside GPS) where the log
   has one;
2. the GPS messages' time of week (``Time`` or ``TimeMS``, rows with a 3D fix);
3. the performance monitor: a PM message every 1000 main loops, ``NLoop`` loops since the
   last one, at the main loop's known rate (:data:`MAIN_LOOP_HZ`).

Between anchors a row's time is interpolated over the count of the most frequent message
type (logged at a fixed loop divisor), which keeps bursts of other messages from bending the
clock; before the first and after the last anchor it is extrapolated at that type's rate,
and the table's warnings say so. The file is read line by line.
"""

from __future__ import annotations

import contextlib
import io
import os
from array import array
from collections import Counter

import numpy as np

from quadgs.importers.dataflash import Messages, MessageType, to_flight_table
from quadgs.importers.errors import LogImportError
from quadgs.importers.files import Progress, open_binary
from quadgs.importers.table import FlightTable

#: Bytes of each DataFlash format character (to check an FMT's length field).
FORMAT_BYTES = {
    "a": 64,
    "b": 1,
    "B": 1,
    "h": 2,
    "H": 2,
    "i": 4,
    "I": 4,
    "f": 4,
    "d": 8,
    "n": 4,
    "N": 16,
    "Z": 64,
    "c": 2,
    "C": 2,
    "e": 4,
    "E": 4,
    "L": 4,
    "M": 1,
    "q": 8,
    "Q": 8,
}
TEXT_FORMATS = frozenset("nNZa")
#: ArduCopter's main loop on an APM 2 [Hz]: PM.NLoop counts these loops.
MAIN_LOOP_HZ = 100.0
#: GPS fix status of a 3D fix.
GPS_3D_FIX = 3
#: Extrapolation uses the anchors within this span [s] of the end it extends.
EXTRAPOLATE_SPAN_S = 10.0


class _Type:
    """One message type's rows while the file is read: numbers in compact arrays."""

    def __init__(self, name: str, columns: tuple[str, ...], formats: str) -> None:
        self.name = name
        self.columns = columns
        self.formats = formats
        self.numbers = [array("d") for _ in columns]
        self.texts: dict[int, list[str]] = {
            k: [] for k, code in enumerate(formats) if code in TEXT_FORMATS or code == "M"
        }
        self.positions = array("q")  # each row's index among all data rows of the file

    def add(self, cells: list[str], position: int) -> None:
        for k, cell in enumerate(cells):
            try:
                number = float(cell)
            except ValueError:
                number = float("nan")
            self.numbers[k].append(number)
            if k in self.texts:
                self.texts[k].append(cell)
        self.positions.append(position)

    def __len__(self) -> int:
        return len(self.positions)

    def column(self, name: str) -> np.ndarray:
        return np.frombuffer(self.numbers[self.columns.index(name)], dtype=float)


def _parse_fmt(path: object, number: int, cells: list[str]) -> _Type:
    where = f"{path} line {number}"
    if len(cells) < 4:
        raise LogImportError(f"{where}: broken FMT (needs type, length, name, format, columns)")
    try:
        length = int(cells[1])
    except ValueError:
        raise LogImportError(f"{where}: broken FMT (length {cells[1]!r} is not a number)") from None
    name, fmt = cells[2], cells[3]
    columns = tuple(c for c in cells[4:] if c)
    bad = sorted(set(fmt) - set(FORMAT_BYTES))
    if bad:
        raise LogImportError(f"{where}: broken FMT for {name}: unknown format character {bad[0]!r}")
    # FMT's own definition is never used to parse (FMT lines are read as above), and the
    # 3.0 logs list one column fewer than its format has.
    if name != "FMT" and len(columns) != len(fmt):
        raise LogImportError(
            f"{where}: broken FMT for {name}: {len(fmt)} format characters for "
            f"{len(columns)} columns"
        )
    size = 3 + sum(FORMAT_BYTES[c] for c in fmt)
    if name != "FMT" and size != length:
        raise LogImportError(
            f"{where}: broken FMT for {name}: format {fmt!r} is {size} bytes, the FMT says {length}"
        )
    return _Type(name, columns, fmt)


def _read(
    path: str | os.PathLike, progress: Progress | None
) -> tuple[dict[str, _Type], dict[str, float], list[str]]:
    types: dict[str, _Type] = {}
    params: dict[str, float] = {}
    unknown: Counter[str] = Counter()
    wrong: Counter[str] = Counter()
    first_wrong: dict[str, int] = {}
    number = 0
    rows = 0
    with open_binary(path) as raw:
        text = io.TextIOWrapper(raw, encoding="utf-8", errors="replace", newline="")
        try:
            for number, line in enumerate(text, start=1):
                cells = [c.strip() for c in line.split(",")]
                head = cells[0]
                if head == "FMT":
                    t = _parse_fmt(path, number, cells[1:])
                    types.setdefault(t.name, t)
                    continue
                if head == "PARM" and len(cells) >= 3:
                    with contextlib.suppress(ValueError):
                        params.setdefault(cells[1], float(cells[2]))
                    continue
                t = types.get(head)
                if t is None:
                    if types and head:
                        unknown[head] += 1
                    continue
                values = cells[1:]
                n = len(t.columns)
                if len(values) > n and t.formats[-1:] in TEXT_FORMATS:
                    values = [*values[: n - 1], ",".join(values[n - 1 :])]
                if len(values) != n:
                    wrong[head] += 1
                    first_wrong.setdefault(head, number)
                    continue
                t.add(values, rows)
                rows += 1
                if progress is not None and number % 20000 == 0:
                    progress(number, 0)
        except (EOFError, OSError) as exc:
            raise LogImportError(
                f"{path} line {number}: the file is cut or damaged ({exc})"
            ) from None
    if not types:
        raise LogImportError(f"{path}: no FMT lines: not a DataFlash text log")
    warnings = [f"{n} {name} lines of a type with no FMT left out" for name, n in unknown.items()]
    warnings += [
        f"{n} {name} lines with the wrong number of fields left out (first at line "
        f"{first_wrong[name]})"
        for name, n in wrong.items()
    ]
    return types, params, warnings


def _anchors(types: dict[str, _Type]) -> tuple[np.ndarray, np.ndarray, str]:
    """Positions (index among all data rows) and times [s] of rows whose time is known."""
    pos: list[np.ndarray] = []
    t: list[np.ndarray] = []
    for ty in types.values():
        for column, scale in (("TimeUS", 1e-6), ("TimeMS", 1e-3)):
            if column in ty.columns and not (ty.name == "GPS" and column == "TimeMS") and len(ty):
                pos.append(np.frombuffer(ty.positions, dtype=np.int64))
                t.append(ty.column(column) * scale)
                break
    if pos:
        return np.concatenate(pos), np.concatenate(t), "the rows' own boot clock"
    p_out = np.zeros(0, np.int64)
    t_out = np.zeros(0)
    clock = ""
    gps = types.get("GPS")
    column = next((c for c in ("Time", "TimeMS", "GMS") if gps and c in gps.columns), None)
    if gps is not None and column is not None and len(gps):
        ok = gps.column(column) > 0
        if "Status" in gps.columns:
            ok &= gps.column("Status") >= GPS_3D_FIX
        p_out = np.frombuffer(gps.positions, dtype=np.int64)[ok]
        t_out = gps.column(column)[ok] * 1e-3
        clock = "GPS time of week" if ok.any() else ""
    pm = types.get("PM")
    if pm is not None and "NLoop" in pm.columns and len(pm):
        pm_pos = np.frombuffer(pm.positions, dtype=np.int64)
        pm_dt = pm.column("NLoop") / MAIN_LOOP_HZ
        p_out, t_out = _chain_pm(p_out, t_out, pm_pos, pm_dt)
        clock = f"{clock} and " if clock else ""
        clock += f"PM every NLoop loops at {MAIN_LOOP_HZ:g} Hz"
    return p_out, t_out, clock


def _chain_pm(
    pos: np.ndarray, t: np.ndarray, pm_pos: np.ndarray, pm_dt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Extend GPS anchors with the PM messages outside them (PM k came pm_dt[k] after
    PM k-1); with no GPS anchor, the PM chain alone from 0."""
    if len(pos) == 0:
        return pm_pos, np.cumsum(pm_dt)
    order = np.argsort(pos)
    pos, t = pos[order], t[order]
    inside = np.flatnonzero((pm_pos >= pos[0]) & (pm_pos <= pos[-1]))
    if len(inside) == 0:
        return pos, t
    times = np.full(len(pm_pos), np.nan)
    times[inside] = np.interp(pm_pos[inside], pos, t)
    for i in range(inside[0] - 1, -1, -1):
        times[i] = times[i + 1] - pm_dt[i + 1]
    for i in range(inside[-1] + 1, len(pm_pos)):
        times[i] = times[i - 1] + pm_dt[i]
    outside = (pm_pos < pos[0]) | (pm_pos > pos[-1])
    return np.concatenate([pos, pm_pos[outside]]), np.concatenate([t, times[outside]])


#: Message types logged in bursts rather than at a steady rate: never the clock's tick.
BURST_TYPES = frozenset({"DU32", "D32", "PARM", "MSG", "CMD", "EV", "ERR", "MODE"})


def _row_times(
    types: dict[str, _Type], path: object
) -> tuple[dict[str, np.ndarray], str, list[str]]:
    pos, t, clock = _anchors(types)
    if len(pos) < 2:
        raise LogImportError(
            f"{path}: no clock: no time field in the rows, fewer than two GPS fixes and no PM "
            "messages to rebuild time from"
        )
    sort = np.argsort(pos, kind="stable")
    pos, t = pos[sort], t[sort]
    keep = np.concatenate([[True], np.diff(t) > 0]) & (np.maximum.accumulate(t) <= t)
    warnings = []
    if not keep.all():
        warnings.append(f"{int((~keep).sum())} time anchors that ran backwards were left out")
    pos, t = pos[keep], t[keep]
    # The tick: how many rows of the most frequent type came before a row.
    # ArduCopter 3.1 logs its DU32 debug rows in bursts (2845 of them against 1100 ATT in
    # mechanical_fail.log): counting them would give every row between two bursts one time.
    steady = [ty for name, ty in types.items() if name not in BURST_TYPES] or list(types.values())
    tick_type = max(steady, key=len)
    tick_pos = np.frombuffer(tick_type.positions, dtype=np.int64)

    def tick(p: np.ndarray) -> np.ndarray:
        return np.searchsorted(tick_pos, p, side="right").astype(float)

    x = tick(pos)
    # Several anchors on one tick (a PM and a GPS between two ticks): keep the first.
    first = np.concatenate([[True], np.diff(x) > 0])
    x, t = x[first], t[first]
    if len(x) < 2:
        raise LogImportError(f"{path}: no clock: the time anchors fall on one {tick_type.name} row")
    rate = _tick_rate(x, t)
    out: dict[str, np.ndarray] = {}
    n_before = n_after = 0
    for name, ty in types.items():
        k = tick(np.frombuffer(ty.positions, dtype=np.int64))
        times = np.interp(k, x, t)
        before, after = k < x[0], k > x[-1]
        times[before] = t[0] + (k[before] - x[0]) / rate[0]
        times[after] = t[-1] + (k[after] - x[-1]) / rate[1]
        n_before += int(before.sum())
        n_after += int(after.sum())
        out[name] = times
    if n_before or n_after:
        warnings.append(
            f"times of {n_before} rows before the first and {n_after} after the last clock "
            f"anchor extrapolated at the {tick_type.name} rate ({rate[0]:.2f} and "
            f"{rate[1]:.2f} Hz)"
        )
    if "boot clock" not in clock:
        warnings.append(
            f"no time in the rows: rebuilt from the {clock}, interpolated over the "
            f"{tick_type.name} count"
        )
    return out, clock, warnings


def _tick_rate(x: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """Ticks per second [Hz] near the first and near the last anchor."""

    def rate(i0: int, i1: int) -> float:
        dt = abs(t[i1] - t[i0])
        return abs(x[i1] - x[i0]) / dt if dt > 0 else float("nan")

    last = len(t) - 1
    near_start = int(np.searchsorted(t, t[0] + EXTRAPOLATE_SPAN_S))
    near_end = int(np.searchsorted(t, t[-1] - EXTRAPOLATE_SPAN_S)) - 1
    start = rate(0, min(max(near_start, 1), last))
    end = rate(min(max(near_end, 0), last - 1), last)
    fallback = rate(0, last)
    return (start if start > 0 else fallback, end if end > 0 else fallback)


def read_messages_text(path: str | os.PathLike, progress: Progress | None = None) -> Messages:
    """Read a DataFlash text log's messages with rebuilt times.

    Raises
    ------
    LogImportError
        For a broken FMT (line named), a file with no FMT, or no clock to rebuild.
    """
    types, params, warnings = _read(path, progress)
    if not any(len(t) for t in types.values()):
        raise LogImportError(f"{path}: FMT definitions but no data lines")
    times, clock, time_warnings = _row_times(types, path)
    out = {}
    for name, ty in types.items():
        if not len(ty):
            continue
        columns: dict[str, np.ndarray] = {}
        for k, column in enumerate(ty.columns):
            numbers = np.frombuffer(ty.numbers[k], dtype=float)
            if k in ty.texts and (ty.formats[k] in TEXT_FORMATS or np.isnan(numbers).any()):
                columns[column] = np.array(ty.texts[k], dtype=object)
            else:
                columns[column] = numbers
        out[name] = MessageType(name, ty.columns, ty.formats, times[name], columns)
    return Messages(
        path=str(path),
        kind="ardupilot-text",
        types=out,
        formats={name: ty.columns for name, ty in types.items()},
        parameters=params,
        clock=clock if "boot" in clock else f"rebuilt from the {clock}",
        warnings=tuple(warnings + time_warnings),
    )


def read_dataflash_text(path: str | os.PathLike, progress: Progress | None = None) -> FlightTable:
    """Import an ArduPilot DataFlash text log (plain or gzip) as a flight table."""
    return to_flight_table(read_messages_text(path, progress))
