"""Fly one sweep flight in a worker, and stream the sweep's outcomes into a Parquet table.

:func:`fly` is the task function :func:`quadgs.runner.executor.run_tasks` sends to the workers:
it flies a :class:`~quadgs.runner.sweep.SweepFlight`, writes its recording if asked, and returns
a row of figures a person compares variants by. :class:`SweepTable` appends rows as they come
(a row group every ``ROWS_PER_GROUP`` rows and at close), so a sweep stopped half-way leaves a
readable table of what had finished.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quadgs.runner.executor import Outcome
from quadgs.runner.sweep import Sweep, SweepFlight

#: Height [m] above which the vehicle counts as airborne (clear of the landing cut's 0.15 m).
AIRBORNE_HEIGHT_M = 0.2
#: Tilt [deg] beyond which a flight is counted as out of control.
LOST_TILT_DEG = 60.0
#: Rows buffered before a Parquet row group is written.
ROWS_PER_GROUP = 64

#: The figures :func:`fly` returns, with their Parquet types.
METRICS: dict[str, str] = {
    "ticks": "int64",
    "airborne_s": "float64",
    "height_rms_error_m": "float64",
    "tilt_max_deg": "float64",
    "armed_at_end": "bool_",
    "lost_control": "bool_",
}


def fly(task: SweepFlight) -> dict[str, Any]:
    """Fly one sweep flight; return its figures (:data:`METRICS`) as a dict.

    Heights are the firmware's range-finder height, as the telemetry carries it; the height
    error is ``z - z_ref`` over the ticks airborne with a reference above the floor [m].
    """
    from quadgs.effects import parse_effects
    from quadgs.simulator.batch import simulate

    result = simulate(
        task.script,
        task.duration_s,
        firmware=task.firmware,
        effects=parse_effects(task.effects),
        seed=task.seed,
    )
    if task.record is not None:
        Path(task.record).parent.mkdir(parents=True, exist_ok=True)
        result.write_recording(task.record)
    tel = result.telemetry
    period_s = float(np.median(np.diff(result.t_s))) if result.t_s.size > 1 else 0.0
    height = tel["z"]
    airborne = np.nan_to_num(height, nan=0.0) > AIRBORNE_HEIGHT_M
    metrics: dict[str, Any] = {
        "ticks": int(result.t_s.size),
        "airborne_s": float(airborne.sum() * period_s),
    }
    if result.profile == "full":
        tracking = airborne & (np.nan_to_num(tel["z_ref"], nan=0.0) > AIRBORNE_HEIGHT_M)
        err = (height - tel["z_ref"])[tracking]
        tilt = np.degrees(np.nanmax(np.abs(np.stack([tel["phi"], tel["theta"]])), axis=0))
        armed = tel["armed"][~np.isnan(tel["armed"])]
        metrics |= {
            "height_rms_error_m": float(np.sqrt(np.mean(err**2))) if err.size else math.nan,
            "tilt_max_deg": float(np.nanmax(tilt)) if np.isfinite(tilt).any() else math.nan,
            "armed_at_end": bool(armed.size and armed[-1] > 0.5),
        }
        metrics["lost_control"] = bool(metrics["tilt_max_deg"] > LOST_TILT_DEG)
    else:
        metrics |= {
            "height_rms_error_m": math.nan,
            "tilt_max_deg": math.nan,
            "armed_at_end": False,
            "lost_control": False,
        }
    return metrics


class SweepTable:
    """The sweep's outcomes as one Parquet file, written as they arrive.

    One row per flight: the flight's key (``flight``, ``commands``, ``seed``, ``effects``), one
    column per varied effect parameter (``id.name``, NaN where the flight lacks that effect),
    the :data:`METRICS`, and ``status`` (``ok`` or ``failed``), ``error``, ``attempts``,
    ``wall_s`` and ``recording``.
    """

    def __init__(self, path: str | Path, sweep: Sweep) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        self._pa = pa
        self.path = Path(path)
        self._columns = sweep.parameter_columns
        fields = [
            pa.field("flight", pa.int64()),
            pa.field("commands", pa.string()),
            pa.field("seed", pa.int64()),
            pa.field("effects", pa.string()),
            *(pa.field(c, pa.float64()) for c in self._columns),
            *(pa.field(name, getattr(pa, kind)()) for name, kind in METRICS.items()),
            pa.field("status", pa.string()),
            pa.field("error", pa.string()),
            pa.field("attempts", pa.int64()),
            pa.field("wall_s", pa.float64()),
            pa.field("recording", pa.string()),
        ]
        self.schema = pa.schema(fields)
        self._writer = pq.ParquetWriter(self.path, self.schema)
        self._rows: list[dict[str, Any]] = []
        self.written = 0
        self.failed: list[Outcome] = []

    def add(self, outcome: Outcome) -> None:
        """Add one flight's outcome (a failure is a row too, with its error)."""
        task: SweepFlight = outcome.task
        row: dict[str, Any] = {
            "flight": task.flight,
            "commands": Path(task.commands).name,
            "seed": task.seed,
            "effects": ";".join(task.effects),
            **dict.fromkeys(self._columns, math.nan),
            **_parameters(task.effects),
            **dict.fromkeys(METRICS),
            "status": "ok" if outcome.ok else "failed",
            "error": outcome.error,
            "attempts": outcome.attempts,
            "wall_s": outcome.wall_s,
            "recording": task.record if outcome.ok else None,
        }
        if outcome.ok:
            row.update(outcome.result)
        else:
            self.failed.append(outcome)
        self._rows.append(row)
        if len(self._rows) >= ROWS_PER_GROUP:
            self._flush()

    def _flush(self) -> None:
        if self._rows:
            table = self._pa.Table.from_pylist(self._rows, schema=self.schema)
            self._writer.write_table(table)
            self.written += len(self._rows)
            self._rows = []

    def close(self) -> None:
        """Write what is buffered and close the file (the footer makes it readable)."""
        self._flush()
        self._writer.close()

    def __enter__(self) -> SweepTable:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _parameters(effects: Sequence[str]) -> dict[str, float]:
    out = {}
    for spec in effects:
        effect_id, _, params = spec.partition(":")
        for pair in filter(None, params.split(",")):
            name, _, value = pair.partition("=")
            out[f"{effect_id}.{name}"] = float(value)
    return out
