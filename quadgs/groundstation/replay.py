"""Replay a recording through the page's plots and 3D view: play, pause, a time cursor.

:class:`Replay` turns a :class:`protocol.recording.Recording` into the same column windows the
live station gives the page (:meth:`groundstation.station.Station.window`), so one drawing
pipeline serves both. Time is the recording's own: ``t_ms`` when present, else ``rx_s``.

A log of another flight stack (PX4, ArduPilot, research tables; chosen by content) is
imported (:mod:`quadgs.importers`) and shown through the same columns by
:func:`table_recording`: attitude, height above the floor, vertical speed, and the first four
motor commands drawn as ``1000 + 1000 * command`` on the page's microsecond scale.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from quadgs.protocol.errors import RecordingError
from quadgs.protocol.recording import Recording, read_recording

#: Imported logs are drawn on a uniform grid no finer than this [s] (display only; the
#: analysis reads the log's own samples).
DISPLAY_STEP_S = 0.02
#: The page's motor plot is in microseconds: a 0..1 command is drawn as 1000 + 1000 * it.
PWM_OF_COMMAND_US = (1000.0, 1000.0)


def _on_grid(t_grid: np.ndarray, t_s: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` at ``t_grid`` (linear between samples, NaN outside the samples)."""
    values = np.asarray(values, dtype=float)
    good = np.isfinite(values)
    if good.sum() < 2:
        return np.full(len(t_grid), np.nan)
    out = np.interp(t_grid, t_s[good], values[good])
    out[(t_grid < t_s[good][0]) | (t_grid > t_s[good][-1])] = np.nan
    return out


def table_recording(table: object) -> Recording:
    """An imported flight table as the page's columns on a uniform time grid.

    Parameters
    ----------
    table : importers.table.FlightTable
        The imported log.

    Returns
    -------
    Recording
        Columns ``t_ms``, and where the log has them ``phi, theta, psi, phi_ref, theta_ref,
        z, z_ref, w, p, q, r, ax, ay, az, pwm1..pwm4``; ``meta`` says what was drawn how.
    """
    from quadgs.importers.phases import locate_phases

    # From t = 0, so that the cursor shows the times the analysis reports.
    hi = table.span_s[1]  # type: ignore[attr-defined]
    step = DISPLAY_STEP_S
    t = np.arange(0.0, hi + step / 2, step)
    data: dict[str, np.ndarray] = {"t_ms": t * 1e3}
    series = table.series  # type: ignore[attr-defined]

    def put(names: tuple[str, ...], channel: str, scale: float = 1.0) -> None:
        if channel in series:
            s = series[channel]
            values = s.values.reshape(len(s), -1)
            for k, name in enumerate(names):
                if k < values.shape[1]:
                    data[name] = _on_grid(t, s.t_s, values[:, k] * scale)

    put(("phi", "theta", "psi"), "attitude_rad")
    put(("phi_ref", "theta_ref"), "attitude_sp_rad")
    put(("p", "q", "r"), "rates_radps")
    put(("ax", "ay", "az"), "accel_mps2")
    phases = locate_phases(table)  # type: ignore[arg-type]
    meta = {"source": str(table.path), "kind": str(table.kind)}  # type: ignore[attr-defined]
    if phases.height_source:
        data["z"] = _on_grid(t, phases.t_s, phases.height_m)
        meta["z"] = f"height above the floor from {phases.height_source}"
        if "position_sp_ned_m" in series and "position_ned_m" in series:
            # The setpoint is in the estimate's frame, whose floor need not be the height
            # source's: draw it as the height plus the estimate's error from it.
            sp, pos = series["position_sp_ned_m"], series["position_ned_m"]
            error = _on_grid(t, pos.t_s, pos.values[:, 2]) - _on_grid(t, sp.t_s, sp.values[:, 2])
            data["z_ref"] = data["z"] + error
    if "velocity_ned_mps" in series:
        v = series["velocity_ned_mps"]
        data["w"] = _on_grid(t, v.t_s, v.values[:, 2])  # NED down, as the page's w
    offset, scale = PWM_OF_COMMAND_US
    if "motor_cmd" in series:
        m = series["motor_cmd"]
        for k in range(min(4, m.values.shape[1])):
            data[f"pwm{k + 1}"] = _on_grid(t, m.t_s, offset + scale * m.values[:, k])
        meta["pwm"] = (
            f"motors 1-{min(4, m.values.shape[1])} of {m.values.shape[1]}, drawn as "
            f"{offset:g} + {scale:g} * command"
        )
    return Recording(
        path=str(table.path),  # type: ignore[attr-defined]
        meta=meta,
        columns=tuple(data),
        data=data,
        warnings=list(table.warnings),  # type: ignore[attr-defined]
    )


class Replay:
    """A cursor over one recording.

    Parameters
    ----------
    recording : Recording
        What to replay; needs ``t_ms`` or ``rx_s``.
    """

    def __init__(self, recording: Recording) -> None:
        data = recording.data
        if "t_ms" in data and len(data["t_ms"]) and not np.isnan(data["t_ms"]).all():
            t_s = data["t_ms"] * 1e-3
        elif "rx_s" in data:
            t_s = data["rx_s"]
        else:
            raise RecordingError(f"{recording.path}: no t_ms or rx_s column to replay by")
        if len(t_s) < 2:
            raise RecordingError(f"{recording.path}: fewer than two rows, nothing to replay")
        self.recording = recording
        self.name = str(recording.path)
        self.t_s = t_s - t_s[0]
        self.data = data
        self.duration_s = float(self.t_s[-1])
        self._lock = threading.Lock()
        self._cursor_s = 0.0
        self._playing = False
        self._played_at: float | None = None

    @classmethod
    def open(cls, path: str) -> Replay:
        """Read ``path`` and replay it: a quadrec/1 recording, or a log of another flight
        stack (imported); errors name the file and what is wrong.

        Raises
        ------
        protocol.errors.RecordingError
            Naming the file and what is wrong, for either kind.
        """
        from quadgs.importers.detect import foreign_kind, import_log
        from quadgs.importers.errors import LogImportError

        try:
            if foreign_kind(path) is not None:
                return cls(table_recording(import_log(path)))
        except LogImportError as error:
            # The page reports a RecordingError for any file it cannot replay.
            raise RecordingError(str(error)) from None
        return cls(read_recording(path, strict=False))

    @property
    def playing(self) -> bool:
        """Whether the cursor advances with the clock."""
        return self._playing

    def cursor_s(self, now_s: float) -> float:
        """Recording time [s] at the station's clock ``now_s`` [s]."""
        with self._lock:
            return self._cursor_at(now_s)

    def _cursor_at(self, now_s: float) -> float:
        if not self._playing or self._played_at is None:
            return self._cursor_s
        t = self._cursor_s + (now_s - self._played_at)
        return min(t, self.duration_s)

    def play(self, now_s: float) -> None:
        """Advance in real time from the cursor (from the start once at the end)."""
        with self._lock:
            if self._cursor_at(now_s) >= self.duration_s:
                self._cursor_s = 0.0
            self._playing = True
            self._played_at = now_s

    def pause(self, now_s: float) -> None:
        """Hold the cursor where it is."""
        with self._lock:
            self._cursor_s = self._cursor_at(now_s)
            self._playing = False
            self._played_at = None

    def seek(self, t_s: float, now_s: float) -> None:
        """Move the cursor to recording time ``t_s`` [s] (clamped)."""
        with self._lock:
            self._cursor_s = min(max(t_s, 0.0), self.duration_s)
            if self._playing:
                self._played_at = now_s

    def window(self, seconds: float, now_s: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Rows in ``(cursor - seconds, cursor]``.

        Returns
        -------
        x : numpy.ndarray
            Recording time [s] of each row.
        columns : dict
            Each recorded column over the same rows.
        """
        cursor = self.cursor_s(now_s)
        lo = int(np.searchsorted(self.t_s, cursor - seconds, side="right"))
        hi = int(np.searchsorted(self.t_s, cursor, side="right"))
        return self.t_s[lo:hi], {name: values[lo:hi] for name, values in self.data.items()}

    def at(self, now_s: float) -> dict[str, float]:
        """The row at the cursor, by column (NaN for none)."""
        cursor = self.cursor_s(now_s)
        i = int(np.searchsorted(self.t_s, cursor, side="right")) - 1
        if i < 0:
            return {name: math.nan for name in self.data}
        return {name: float(values[i]) for name, values in self.data.items()}
