"""Research flight stacks' bracket-prefixed tables into the flight table.

The tables (:mod:`quadgs.importers.bracket`) are matched by column name and unit against
:data:`RULES`; a column whose unit is not the expected one is left out with a warning rather
than guessed at. Per-motor columns are found by pattern (``Thrust motors normalized <FRAME>
T<i>``), so a stack that logs several frames' columns yields the frame whose motors were
commanded. A motion-capture log beside the flight log (``mocap_<name>``) is read with it, and
a ``vehicleProperties.m`` beside it gives mass and inertia.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadgs.importers.bracket import BracketTable, read_bracket_tables
from quadgs.importers.detect import Progress
from quadgs.importers.errors import LogImportError
from quadgs.importers.table import FlightTable, Series, VehicleFacts


@dataclass(frozen=True)
class Rule:
    """Columns that make one channel.

    Attributes
    ----------
    channel : str
        The flight-table channel.
    columns : tuple of str
        Column names (without units), one per component.
    unit : str
        The unit the header must give each of them.
    scale : float
        Factor applied (-1 turns a NED z into a height).
    """

    channel: str
    columns: tuple[str, ...]
    unit: str
    scale: float = 1.0


def _xyz(prefix: str) -> tuple[str, str, str]:
    return (f"{prefix} x", f"{prefix} y", f"{prefix} z")


#: Channels of the flight log's table.
RULES: tuple[Rule, ...] = (
    Rule("position_ned_m", _xyz("Position"), "m"),
    Rule("velocity_ned_mps", _xyz("Velocity"), "m/s"),
    Rule("attitude_q", tuple(f"Quaternion q{i}" for i in range(4)), "-"),
    Rule("attitude_rad", ("Roll", "Pitch", "Yaw"), "rad"),
    Rule("rates_radps", _xyz("Angular velocity"), "rad/s"),
    Rule("position_sp_ned_m", _xyz("User-defined position"), "m"),
    Rule("velocity_sp_ned_mps", _xyz("User-defined velocity"), "m/s"),
    Rule("thrust_cmd_n", ("U control input U1",), "N"),
    Rule("moment_cmd_nm", ("U control input U2", "U control input U3", "U control input U4"), "Nm"),
)
#: The attitude setpoint: roll and pitch from the attitude loop, yaw from the user reference.
ATTITUDE_SP = Rule("attitude_sp_rad", ("Roll desired", "Pitch desired", "User-defined yaw"), "rad")
#: Channels of a motion-capture table.
MOCAP_RULES: tuple[Rule, ...] = (Rule("height_mocap_m", ("Mocap position z",), "m", -1.0),)
#: Used from the motion-capture table only when the flight log has no estimate of its own.
MOCAP_FALLBACK: tuple[Rule, ...] = (
    Rule("position_ned_m", _xyz("Mocap position"), "m"),
    Rule("velocity_ned_mps", _xyz("Mocap Velocity"), "m/s"),
    Rule("attitude_q", tuple(f"Mocap Quaternion q{i}" for i in range(4)), "-"),
    Rule("rates_radps", _xyz("Mocap Angular velocity"), "rad/s"),
)
_MOTOR_CMD = re.compile(r"^Thrust motors normalized (\S+) T(\d+)$")
_MOTOR_N = re.compile(r"^Thrust motors (\S+) T(\d+)$")
_MASS = re.compile(r"\bmass\s*=\s*([-+0-9.eE]+)")
_INERTIA = re.compile(r"\binertia_mat\s*=\s*\[([^\]]*)\]", re.S)


def _time_column(table: BracketTable) -> str | None:
    for name, unit in zip(table.names, table.units, strict=True):
        if unit == "s" and name.lower().endswith("time"):
            return name
    return None


def _ordered(table: BracketTable, path: str, warnings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The table's time column and the row order that sorts it (lines of several threads
    can be written out of order)."""
    name = _time_column(table)
    if name is None:
        raise LogImportError(
            f"{path} line {table.header_line}: the {table.tag} table has no '... time [s]' column"
        )
    t = table.column(name)
    order = np.argsort(t, kind="stable")
    late = int(np.sum(np.diff(t) < 0))
    if late:
        warnings.append(f"{table.tag}: {late} rows were written out of time order and sorted")
    return t[order], order


def _apply(
    rules: tuple[Rule, ...],
    table: BracketTable,
    t_s: np.ndarray,
    order: np.ndarray,
    series: dict[str, Series],
    warnings: list[str],
) -> None:
    for rule in rules:
        if rule.channel in series or not all(c in table for c in rule.columns):
            continue
        wrong = [c for c in rule.columns if table.unit(c) != rule.unit]
        if wrong:
            warnings.append(
                f"{table.tag}: {wrong[0]!r} is in [{table.unit(wrong[0])}], not [{rule.unit}]; "
                f"{rule.channel} left out"
            )
            continue
        cols = np.stack([table.column(c)[order] for c in rule.columns], axis=1) * rule.scale
        values = cols[:, 0] if len(rule.columns) == 1 else cols
        what = ", ".join(rule.columns)
        sign = "-" if rule.scale == -1.0 else ""
        series[rule.channel] = Series(t_s, values, f"{table.tag}: {sign}{what}")


def _motors(
    table: BracketTable, t_s: np.ndarray, order: np.ndarray, series: dict[str, Series]
) -> str | None:
    """Per-motor channels of the frame whose motors were commanded; its name."""
    frames: dict[str, dict[int, str]] = {}
    frames_n: dict[str, dict[int, str]] = {}
    for name in table.names:
        if match := _MOTOR_CMD.match(name):
            frames.setdefault(match.group(1), {})[int(match.group(2))] = name
        elif match := _MOTOR_N.match(name):
            frames_n.setdefault(match.group(1), {})[int(match.group(2))] = name
    best, best_activity = None, 0.0
    for frame, cols in frames.items():
        activity = float(np.nanmax(np.abs([table.column(c) for c in cols.values()]), initial=0.0))
        if activity > best_activity or (
            activity == best_activity and best is not None and len(cols) > len(frames[best])
        ):
            best, best_activity = frame, activity
    if best is None or best_activity == 0.0:
        return None
    numbers = sorted(frames[best])
    cmd = np.stack([table.column(frames[best][i])[order] for i in numbers], axis=1)
    series["motor_cmd"] = Series(
        t_s, cmd, f"{table.tag}: Thrust motors normalized {best} T{numbers[0]}..T{numbers[-1]}"
    )
    if best in frames_n and sorted(frames_n[best]) == numbers:
        thrust = np.stack([table.column(frames_n[best][i])[order] for i in numbers], axis=1)
        series["motor_thrust_cmd_n"] = Series(
            t_s, thrust, f"{table.tag}: Thrust motors {best} T{numbers[0]}..T{numbers[-1]} [N]"
        )
    return best


def read_vehicle_properties(path: Path) -> tuple[float | None, np.ndarray | None]:
    """Mass [kg] and inertia [kg m^2] from a MATLAB ``vehicleProperties.m`` (``vp.mass = ..;``
    and ``vp.inertia_mat = [..];``); ``None`` for what it does not set."""
    text = path.read_text(encoding="utf-8", errors="replace")
    text = "\n".join(line.split("%", 1)[0] for line in text.splitlines())
    mass = _MASS.search(text)
    inertia = _INERTIA.search(text)
    mass_kg = float(mass.group(1)) if mass else None
    inertia_kgm2 = None
    if inertia:
        numbers = [float(x) for x in re.split(r"[\s,;]+", inertia.group(1).strip()) if x]
        if len(numbers) == 9:
            inertia_kgm2 = np.array(numbers).reshape(3, 3)
    return mass_kg, inertia_kgm2


def _mocap_beside(path: Path) -> Path | None:
    for name in (f"mocap_{path.name}", f"mocap_{path.name.removesuffix('.gz')}"):
        candidate = path.with_name(name)
        if candidate != path and candidate.is_file():
            return candidate
    return None


def read_bracket_log(path: str | os.PathLike, progress: Progress | None = None) -> FlightTable:
    """Import a research stack's bracket-prefixed log (and its motion-capture log beside it).

    Parameters
    ----------
    path : str or path
        The flight log (or a motion-capture log alone), plain or gzip.
    progress : callable, optional
        As for :func:`quadgs.importers.bracket.read_bracket_tables`.

    Returns
    -------
    FlightTable
        ``kind = "bracket-table"``; t = 0 at the flight table's first time value.

    Raises
    ------
    LogImportError
        For a file the generic reader refuses, or one with no timed table.
    """
    path = Path(path)
    tables = read_bracket_tables(path, progress)
    warnings: list[str] = []
    mocap_path = _mocap_beside(path)
    mocap_tables = read_bracket_tables(mocap_path, progress) if mocap_path else {}
    flight_tables = [t for t in tables.values() if any(r.columns[0] in t for r in RULES)]
    mocap_all = [
        t for t in [*tables.values(), *mocap_tables.values()] if MOCAP_RULES[0].columns[0] in t
    ]
    if not flight_tables and not mocap_all:
        tags = ", ".join(tables)
        raise LogImportError(
            f"{path}: bracket tables ({tags}) with none of the columns quadgs knows "
            "(Position x [m], U control input U1 [N], Mocap position z [m], ...)"
        )
    timed = [(t, *_ordered(t, str(path), warnings)) for t in [*flight_tables, *mocap_all]]
    timed = [(t, ts, o) for t, ts, o in timed if len(ts)]
    if not timed:
        raise LogImportError(f"{path}: the tables have a header but no data rows")
    t0 = float(timed[0][1][0])
    series: dict[str, Series] = {}
    frame = None
    for table, t, order in timed:
        if table.skipped:
            warnings.append(
                f"{table.tag}: {table.skipped} rows with the wrong number of cells left out "
                f"(first at line {table.first_skipped_line})"
            )
        t_s = t - t0
        if table in flight_tables:
            _apply((*RULES, ATTITUDE_SP), table, t_s, order, series, warnings)
            frame = _motors(table, t_s, order, series) or frame
        else:
            _apply((*MOCAP_RULES, *MOCAP_FALLBACK), table, t_s, order, series, warnings)
    facts_from = []
    if mocap_path:
        facts_from.append(f"motion capture from {mocap_path.name}")
    mass_kg = inertia = None
    props = path.with_name("vehicleProperties.m")
    if props.is_file():
        mass_kg, inertia = read_vehicle_properties(props)
        facts_from.append("mass and inertia from vehicleProperties.m beside the log")
    motor_count = series["motor_cmd"].values.shape[1] if "motor_cmd" in series else None
    if motor_count:
        facts_from.append(f"{motor_count} motors: the commanded {frame} motor columns")
    vehicle = VehicleFacts(
        motor_count=motor_count,
        frame=frame,
        mass_kg=mass_kg,
        inertia_kgm2=inertia,
        facts_from=tuple(facts_from),
    )
    first = timed[0][0]
    origin = f"{first.tag} {_time_column(first)} = {t0:g} s"
    return FlightTable(
        path=str(path),
        kind="bracket-table",
        series=series,
        vehicle=vehicle,
        time_origin=origin,
        warnings=tuple(warnings),
    )
