"""A flight table as one CSV file: ``quadgs import LOG --out TABLE.csv``.

Comment lines (``#``) give the format, the source, the time origin, the vehicle facts, each
column's unit and source, what the log lacks and the warnings. Then one header row and one
row per distinct sample time; a cell is empty where that channel was not sampled at that
time (the channels keep their own rates, nothing is interpolated). Vector channels take one
column per component: ``motor_cmd.1`` .. ``motor_cmd.M`` in the log's motor numbering from
1, ``position_ned_m.x``, ``attitude_q.w``, ``attitude_rad.roll``.
"""

from __future__ import annotations

import csv
import os

import numpy as np

from quadgs.importers.table import CHANNEL_SPECS, FlightTable

FORMAT = "quadgs-flight-table/1"
_COMPONENTS = {
    3: ("x", "y", "z"),
    4: ("w", "x", "y", "z"),
}
_EULER = ("roll", "pitch", "yaw")
_EULER_CHANNELS = ("attitude_rad", "attitude_sp_rad", "moment_cmd", "moment_cmd_nm")
#: Rows written per block (memory stays bounded for long logs).
_BLOCK = 20000


def column_names(table: FlightTable) -> list[str]:
    """The CSV's columns after ``t_s``."""
    names = []
    for name, s in table.series.items():
        if s.values.ndim == 1:
            names.append(name)
            continue
        width = s.values.shape[1]
        if CHANNEL_SPECS[name].width == 0:
            parts = [str(i + 1) for i in range(width)]
        elif name in _EULER_CHANNELS:
            parts = list(_EULER)
        else:
            parts = list(_COMPONENTS[width])
        names += [f"{name}.{p}" for p in parts]
    return names


def write_table_csv(table: FlightTable, path: str | os.PathLike) -> int:
    """Write ``table`` to ``path``; returns the number of data rows."""
    times = np.unique(np.concatenate([s.t_s for s in table.series.values()]))
    v = table.vehicle
    with open(path, "w", newline="") as handle:
        handle.write(f"# format: {FORMAT}\n# source: {table.path} ({table.kind})\n")
        handle.write(f"# t = 0 at: {table.time_origin}\n")
        facts = {
            "motor_count": table.motor_count,
            "frame": v.frame,
            "mass_kg": v.mass_kg,
            "inertia_kgm2": None if v.inertia_kgm2 is None else v.inertia_kgm2.tolist(),
        }
        handle.write("# vehicle: " + ", ".join(f"{k}={x}" for k, x in facts.items()) + "\n")
        for name, s in table.series.items():
            handle.write(f"# column {name} [{CHANNEL_SPECS[name].unit}]: {s.source}\n")
        handle.write("# lacks: " + (", ".join(table.lacks) or "nothing") + "\n")
        for w in table.warnings:
            handle.write(f"# warning: {w}\n")
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(["t_s", *column_names(table)])
        index = {name: np.searchsorted(times, s.t_s) for name, s in table.series.items()}
        for start in range(0, len(times), _BLOCK):
            stop = min(start + _BLOCK, len(times))
            block = [[f"{t:.6f}"] for t in times[start:stop]]
            for name, s in table.series.items():
                values = s.values.reshape(len(s), -1)
                width = values.shape[1]
                cells = [[""] * width for _ in range(stop - start)]
                rows = index[name]
                sel = np.flatnonzero((rows >= start) & (rows < stop))
                for i in sel:
                    cells[rows[i] - start] = [_cell(x) for x in values[i]]
                for row, c in zip(block, cells, strict=True):
                    row.extend(c)
            writer.writerows(block)
    return len(times)


def _cell(x: object) -> str:
    if isinstance(x, bool | np.bool_):
        return "1" if x else "0"
    value = float(x)  # type: ignore[arg-type]
    return "" if not np.isfinite(value) else f"{value:.9g}"
