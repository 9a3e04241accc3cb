"""What the analyzer accepts: the longest flight, and the values a recording can hold.

The checks run while the file is read (:class:`RowChecks`, handed to
:func:`protocol.recording.read_recording` as its ``check``), so a recording that breaks one
is refused at its first bad line, within a block of rows of it, whatever the file's size.
The same checks run on a recording given already read (:func:`check_rows`).

A value the vehicle cannot have produced is refused with its line rather than left out: an
analysis that fits around a row it does not believe would give a confident verdict on a
file that is not a flight (pwm1 = 1e308 in one row gave ``motor_gain`` before these checks).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from quadgs.analyzer.errors import AnalysisError
from quadgs.protocol.downlink import FULL_FIELDS

#: Longest recording [s] analysed (first to last row). The analysis holds about 3.5 MB per
#: second of flight (measured: 1.3 GB at 300 s, 3.2 GB at 600 s), so this keeps it under
#: 1 GB (benchmarks/bench_analyzer_memory.py); the thesis's flights last one to three minutes.
MAX_FLIGHT_S = 200.0
#: Servo widths [us] the firmware can write: 0 while stopped, else a pulse the Arduino Servo
#: library passes on (it clamps ``writeMicroseconds`` to 544..2400 us).
PWM_RANGE_US = (0.0, 2400.0)
#: Largest roll or pitch [rad] an Euler-angle estimate can hold.
MAX_TILT_RAD = math.pi
#: Heading [deg]: the compass reading in whole degrees, 0..359 (PROTOCOL.md).
HEADING_RANGE_DEG = (0.0, 360.0)
_PWM = ("pwm1", "pwm2", "pwm3", "pwm4")
#: Only these are checked for a basic-profile line inside a full recording (t_ms, z, w).
_FULL_ONLY = tuple(c for c in FULL_FIELDS if c not in ("t_ms", "z", "w"))


def check_rows(
    name: str,
    col: dict[str, np.ndarray],
    lines: np.ndarray,
    previous_t_ms: float | None = None,
    first_t_ms: float | None = None,
    max_flight_s: float = MAX_FLIGHT_S,
) -> tuple[float | None, float | None]:
    """Refuse the first row that breaks a rule; the rows are the full-profile rows in order.

    Parameters
    ----------
    name : str
        The file (for the message).
    col : dict of str to numpy.ndarray
        The full-profile columns of consecutive rows (basic-profile lines already left out).
    lines : numpy.ndarray
        Each row's line number in the file.
    previous_t_ms, first_t_ms : float or None
        ``t_ms`` [ms] of the row before these and of the first row (for a file read in
        blocks); ``None`` at the start.
    max_flight_s : float
        Longest span [s] from the first row accepted.

    Returns
    -------
    (float or None, float or None)
        The last and the first ``t_ms`` [ms] seen, to pass to the next block.

    Raises
    ------
    AnalysisError
        ``"<file> line <n>: ..."``: a non-finite value, a PWM outside :data:`PWM_RANGE_US`,
        a roll or pitch beyond pi, a heading outside 0..360, time not increasing, or the
        flight longer than ``max_flight_s``.
    """
    n = len(lines)
    if n == 0:
        return previous_t_ms, first_t_ms
    problems: list[tuple[int, str]] = []
    for c in FULL_FIELDS:
        bad = np.flatnonzero(~np.isfinite(col[c]))
        if len(bad):
            problems.append((int(bad[0]), f"column {c!r} is not a finite number"))
    low, high = PWM_RANGE_US
    for c in _PWM:
        v = col[c]
        bad = np.flatnonzero((v < low) | (v > high))
        if len(bad):
            problems.append(
                (int(bad[0]), f"{c} = {v[bad[0]]:g} us is outside the servo's {low:g}..{high:g}")
            )
    for c in ("phi", "theta"):
        bad = np.flatnonzero(np.abs(col[c]) > MAX_TILT_RAD)
        if len(bad):
            problems.append(
                (int(bad[0]), f"{c} = {col[c][bad[0]]:g} rad is beyond pi (not an attitude)")
            )
    heading = col["heading"]
    bad = np.flatnonzero((heading < HEADING_RANGE_DEG[0]) | (heading > HEADING_RANGE_DEG[1]))
    if len(bad):
        problems.append((int(bad[0]), f"heading = {heading[bad[0]]:g} deg is outside 0..360"))
    t_ms = col["t_ms"]
    before = np.concatenate([[previous_t_ms], t_ms[:-1]]) if previous_t_ms is not None else None
    if before is not None:
        back = np.flatnonzero(t_ms <= before)
    else:
        back = np.flatnonzero(np.diff(t_ms) <= 0) + 1
    if len(back):
        i = int(back[0])
        was = previous_t_ms if i == 0 else t_ms[i - 1]
        problems.append((i, f"t_ms does not increase ({was:.0f} then {t_ms[i]:.0f})"))
    first = float(t_ms[0]) if first_t_ms is None else first_t_ms
    over = np.flatnonzero(t_ms - first > max_flight_s * 1000.0)
    if len(over):
        problems.append(
            (
                int(over[0]),
                f"the recording is longer than the analyzer's limit of {max_flight_s:.0f} s "
                f"({max_flight_s / 60:.0f} min): cut it into flights and analyze each",
            )
        )
    if problems:
        i, what = min(problems)
        raise AnalysisError(f"{name} line {lines[i]}: {what}")
    return float(t_ms[-1]), first


@dataclass
class RowChecks:
    """:func:`check_rows` over a file read in blocks (the reader's ``check`` callable).

    Parameters
    ----------
    name : str
        The file (for messages).
    max_flight_s : float
        Longest span [s] accepted.
    """

    name: str
    max_flight_s: float = MAX_FLIGHT_S
    _previous_t_ms: float | None = None
    _first_t_ms: float | None = None
    _full: bool = False

    def __call__(self, columns: Sequence[str], block: np.ndarray, lines: np.ndarray) -> None:
        """Check one block of rows (an empty block: the header only)."""
        if len(block) == 0:
            # Files without the full profile are refused by load_flight with their own words.
            self._full = all(c in columns for c in FULL_FIELDS)
            return
        if not self._full:
            return
        index = {c: i for i, c in enumerate(columns)}
        col = {c: block[:, index[c]] for c in FULL_FIELDS}
        keep = ~np.all([np.isnan(col[c]) for c in _FULL_ONLY], axis=0)
        if not keep.all():
            col = {c: v[keep] for c, v in col.items()}
            lines = lines[keep]
        self._previous_t_ms, self._first_t_ms = check_rows(
            self.name, col, lines, self._previous_t_ms, self._first_t_ms, self.max_flight_s
        )
