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
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from quadgs.importers.dataflash import Messages, MessageType, to_flight_table
from quadgs.importers.detect import Progress, open_binary
from quadgs.importers.errors import LogImportError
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


@dataclass
class _Type:
    name: str
    columns: tuple[str, ...]
    formats: str
    rows: list[list[object]] = field(default_factory=list)
    lines: list[int] = field(default_factory=list)


def _parse_fmt(path: object, number: int, cells: list[str]) -> _Type:
    where = f"{path} line {number}"
    if len(cells) < 5:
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


def _value(cell: str, code: str) -> object:
    if code in TEXT_FORMATS:
        return cell
    try:
        return float(cell)
    except ValueError:
        return cell if code == "M" else float("nan")


def _read(
    path: str | os.PathLike, progress: Progress | None
) -> tuple[dict[str, _Type], dict[str, float], list[tuple[str, int]], list[str]]:
    types: dict[str, _Type] = {}
    params: dict[str, float] = {}
    order: list[tuple[str, int]] = []  # (type, row index) of every data line, in file order
    unknown: Counter[str] = Counter()
    wrong: Counter[str] = Counter()
    first_wrong: dict[str, int] = {}
    number = 0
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
                if len(values) > len(t.columns) and t.formats[-1:] in TEXT_FORMATS:
                    values = [*values[: len(t.columns) - 1], ",".join(values[len(t.columns) - 1 :])]
                if len(values) != len(t.columns):
                    wrong[head] += 1
                    first_wrong.setdefault(head, number)
                    continue
                order.append((head, len(t.rows)))
                t.rows.append([_value(c, f) for c, f in zip(values, t.formats, strict=True)])
                t.lines.append(number)
                if progress is not None and number % 20000 == 0:
                    progress(number, 0)
        except (EOFError, OSError) as exc:
            raise LogImportError(
                f"{path} line {number}: the file is cut or damaged ({exc})"
            ) from None
    if not types:
        raise LogImportError(f"{path}: no FMT lines: not a DataFlash text log")
    warnings = [
        f"{n} {name} lines of a type with no FMT were left out" for name, n in unknown.items()
    ]
    warnings += [
        f"{n} {name} lines with the wrong number of fields left out (first at line "
        f"{first_wrong[name]})"
        for name, n in wrong.items()
    ]
    return types, params, order, warnings


def _anchors(
    types: dict[str, _Type], order: list[tuple[str, int]]
) -> tuple[np.ndarray, np.ndarray, str]:
    """Positions (index into ``order``) and times [s] of rows whose time is known."""
    position = {key: i for i, key in enumerate(order)}
    pos: list[int] = []
    t: list[float] = []
    for t_type in types.values():
        for column, scale in (("TimeUS", 1e-6), ("TimeMS", 1e-3)):
            if column in t_type.columns and not (t_type.name == "GPS" and column == "TimeMS"):
                k = t_type.columns.index(column)
                for i, row in enumerate(t_type.rows):
                    pos.append(position[(t_type.name, i)])
                    t.append(float(row[k]) * scale)  # type: ignore[arg-type]
                break
    if len(pos) >= 2:
        return np.asarray(pos), np.asarray(t), "the rows' own boot clock"
    gps = types.get("GPS")
    if gps is not None and gps.rows:
        column = next((c for c in ("Time", "TimeMS", "GMS") if c in gps.columns), None)
        if column is not None:
            k = gps.columns.index(column)
            status = gps.columns.index("Status") if "Status" in gps.columns else None
            for i, row in enumerate(gps.rows):
                fix = status is None or float(row[status]) >= GPS_3D_FIX  # type: ignore[arg-type]
                if fix and float(row[k]) > 0:  # type: ignore[arg-type]
                    pos.append(position[("GPS", i)])
                    t.append(float(row[k]) * 1e-3)  # type: ignore[arg-type]
    clock = "GPS time of week" if pos else ""
    pm = types.get("PM")
    if pm is not None and "NLoop" in pm.columns and pm.rows:
        k = pm.columns.index("NLoop")
        pm_pos = [position[("PM", i)] for i in range(len(pm.rows))]
        pm_dt = [float(row[k]) / MAIN_LOOP_HZ for row in pm.rows]  # type: ignore[arg-type]
        pos, t = _chain_pm(np.asarray(pos, int), np.asarray(t, float), pm_pos, pm_dt)
        clock = f"{clock} and " if clock else ""
        clock += f"PM every NLoop loops at {MAIN_LOOP_HZ:g} Hz"
        return pos, t, clock
    return np.asarray(pos, int), np.asarray(t, float), clock


def _chain_pm(
    pos: np.ndarray, t: np.ndarray, pm_pos: list[int], pm_dt: list[float]
) -> tuple[np.ndarray, np.ndarray]:
    """Extend GPS anchors with PM messages outside them (PM k came pm_dt[k] after PM k-1)."""
    pos, t = list(pos), list(t)
    if not pos:
        pm_t = np.cumsum(pm_dt)
        return np.asarray(pm_pos), pm_t
    lo, hi = min(pos), max(pos)
    anchors = sorted(zip(pos, t, strict=True))
    a_pos = np.array([p for p, _ in anchors])
    a_t = np.array([v for _, v in anchors])
    inside = [i for i, p in enumerate(pm_pos) if lo <= p <= hi]
    if not inside:
        return a_pos, a_t
    times = {i: float(np.interp(pm_pos[i], a_pos, a_t)) for i in inside}
    for i in range(inside[0] - 1, -1, -1):
        times[i] = times[i + 1] - pm_dt[i + 1]
    for i in range(inside[-1] + 1, len(pm_pos)):
        times[i] = times[i - 1] + pm_dt[i]
    extra = [(pm_pos[i], times[i]) for i in times if pm_pos[i] < lo or pm_pos[i] > hi]
    merged = sorted([*anchors, *extra])
    return np.array([p for p, _ in merged]), np.array([v for _, v in merged])


def _row_times(
    types: dict[str, _Type], order: list[tuple[str, int]], path: object
) -> tuple[dict[str, np.ndarray], str, list[str]]:
    pos, t, clock = _anchors(types, order)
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
    # The tick: how many rows of the most frequent type came before each line.
    counts = Counter(name for name, _ in order)
    tick_type = counts.most_common(1)[0][0]
    is_tick = np.array([name == tick_type for name, _ in order])
    tick = np.cumsum(is_tick).astype(float)
    x = tick[pos]
    # Several anchors on one tick (a PM and a GPS between two ticks): keep the first.
    first = np.concatenate([[True], np.diff(x) > 0])
    x, t = x[first], t[first]
    times = np.interp(tick, x, t)
    rate = _tick_rate(x, t)
    before, after = tick < x[0], tick > x[-1]
    times[before] = t[0] + (tick[before] - x[0]) / rate[0]
    times[after] = t[-1] + (tick[after] - x[-1]) / rate[1]
    if before.any() or after.any():
        warnings.append(
            f"times of {int(before.sum())} rows before the first and {int(after.sum())} after "
            f"the last clock anchor extrapolated at the {tick_type} rate "
            f"({rate[0]:.2f} and {rate[1]:.2f} Hz)"
        )
    if "boot clock" not in clock:
        warnings.append(
            f"no time in the rows: rebuilt from the {clock}, interpolated over the {tick_type} "
            "count"
        )
    by_type: dict[str, list[float]] = {name: [] for name in types}
    for (name, _), value in zip(order, times, strict=True):
        by_type[name].append(float(value))
    return {k: np.asarray(v) for k, v in by_type.items()}, clock, warnings


def _tick_rate(x: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """Ticks per second [Hz] near the first and near the last anchor."""

    def rate(i0: int, i1: int) -> float:
        dt = abs(t[i1] - t[i0])
        return abs(x[i1] - x[i0]) / dt if dt > 0 else float("nan")

    near_start = int(np.searchsorted(t, t[0] + EXTRAPOLATE_SPAN_S))
    near_end = int(np.searchsorted(t, t[-1] - EXTRAPOLATE_SPAN_S)) - 1
    start = rate(0, min(max(near_start, 1), len(t) - 1))
    end = rate(max(near_end, 0) if near_end < len(t) - 1 else len(t) - 2, len(t) - 1)
    fallback = rate(0, len(t) - 1)
    return (start if start > 0 else fallback, end if end > 0 else fallback)


def read_messages_text(path: str | os.PathLike, progress: Progress | None = None) -> Messages:
    """Read a DataFlash text log's messages with rebuilt times.

    Raises
    ------
    LogImportError
        For a broken FMT (line named), a file with no FMT, or no clock to rebuild.
    """
    types, params, order, warnings = _read(path, progress)
    if not order:
        raise LogImportError(f"{path}: FMT definitions but no data lines")
    times, clock, time_warnings = _row_times(types, order, path)
    out = {}
    for name, t in types.items():
        if not t.rows:
            continue
        columns = {}
        for k, column in enumerate(t.columns):
            cells = [row[k] for row in t.rows]
            if t.formats[k] in TEXT_FORMATS or any(isinstance(c, str) for c in cells):
                columns[column] = np.array(cells, dtype=object)
            else:
                columns[column] = np.array(cells, dtype=float)
        out[name] = MessageType(name, t.columns, t.formats, times[name], columns)
    return Messages(
        path=str(path),
        kind="ardupilot-text",
        types=out,
        formats={name: t.columns for name, t in types.items()},
        parameters=params,
        clock=f"rebuilt from the {clock}" if "boot" not in clock else clock,
        warnings=tuple(warnings + time_warnings),
    )


def read_dataflash_text(path: str | os.PathLike, progress: Progress | None = None) -> FlightTable:
    """Import an ArduPilot DataFlash text log (plain or gzip) as a flight table."""
    return to_flight_table(read_messages_text(path, progress))
