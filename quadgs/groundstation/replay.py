"""Replay a recording through the page's plots and 3D view: play, pause, a time cursor.

:class:`Replay` turns a :class:`protocol.recording.Recording` into the same column windows the
live station gives the page (:meth:`groundstation.station.Station.window`), so one drawing
pipeline serves both. Time is the recording's own: ``t_ms`` when present, else ``rx_s``.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from quadgs.protocol.errors import RecordingError
from quadgs.protocol.recording import Recording, read_recording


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
        """Read ``path`` (quadrec/1) and replay it; errors name the file and line."""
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
