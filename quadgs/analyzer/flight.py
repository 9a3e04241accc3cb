"""A recording made ready for analysis: checked columns, flight phases, rest and air samples.

Only the full-profile telemetry columns of PROTOCOL.md are read; ``true_`` columns and the
recording's metadata never enter a decision (RECORDING.md).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadgs.analyzer.errors import AnalysisError
from quadgs.analyzer.limits import RowChecks, check_rows
from quadgs.protocol.downlink import FULL_FIELDS
from quadgs.simulator.params import NOMINAL, VehicleParams

#: Columns the analysis needs: the full profile of PROTOCOL.md.
REQUIRED_COLUMNS: tuple[str, ...] = FULL_FIELDS

#: Flight regimes of RECORDING.md, in the order used for labels.
REGIMES: tuple[str, ...] = (
    "on the floor",
    "take-off",
    "low hover",
    "high hover",
    "manoeuvre",
    "landing",
)

#: Height [m] of the range reading above which the feet are clear of the floor: the feet are
#: h_feet below the centre of mass; the margin keeps the spring's last millimetres out.
AIRBORNE_ABOVE_M = NOMINAL.ground.feet_below_com_m + 0.02
#: Range readings [m] at or above this are the sensor's hold value, not a height.
RANGE_HOLD_FROM_M = NOMINAL.sensors.range_max_m - 0.02
#: Below this height [m] a hover counts as low (ground effect reaches about 2 rotor radii).
LOW_HOVER_BELOW_M = 0.30
#: A stopped vehicle reading below this [m] is on the floor. Well above the rest reading
#: (0.066 m), so that a range finder reading high (an offset) still shows a rest.
REST_BELOW_M = 0.2
#: Longest gap [s] between rows inside one contiguous stretch.
MAX_GAP_S = 0.03


@dataclass(frozen=True)
class Flight:
    """One recording's telemetry as arrays, with the derived masks the analysis uses.

    Attributes
    ----------
    name : str
        The recording's file name (for messages and the report).
    t_s : numpy.ndarray
        Tick times [s] (``t_ms / 1000``), strictly increasing.
    t_ms : numpy.ndarray
        Tick times [ms] as integers.
    pwm_us : numpy.ndarray
        ``(n, 4)`` servo widths [us] as written (0 = stopped).
    col : dict of str to numpy.ndarray
        Every required column by name.
    airborne : numpy.ndarray
        bool per row: armed, some motor commanded and the range reading clear of the floor.
    at_rest : numpy.ndarray
        bool per row: motors stopped for at least 1 s and the reading at floor level.
    range_update : numpy.ndarray
        bool per row: the range finder was read at this tick (every other tick).
    regime : numpy.ndarray
        int index into :data:`REGIMES` per row.
    lines : numpy.ndarray
        The file's line number (1-based) of each row.
    warnings : tuple of str
        What was unusual about the file (no format line, a cut last line, ticks missing),
        for the report.
    set_down_heading_deg : float or None
        The heading [deg from north, as ``quadgs simulate --heading``] the pilot says the
        vehicle was set down at before power-on (``quadgs analyze --set-down-heading``);
        None: not declared, and taken as north, MODEL.md's zero state. Never read from the
        recording: a simulator's own heading is ground truth, which no analysis may read.
    """

    name: str
    t_s: np.ndarray
    t_ms: np.ndarray
    pwm_us: np.ndarray
    col: dict[str, np.ndarray]
    airborne: np.ndarray
    at_rest: np.ndarray
    range_update: np.ndarray
    regime: np.ndarray
    lines: np.ndarray
    warnings: tuple[str, ...] = ()
    set_down_heading_deg: float | None = None

    @property
    def n(self) -> int:
        """Number of rows."""
        return len(self.t_s)

    @property
    def duration_s(self) -> float:
        """Time [s] from the first to the last row."""
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def airborne_s(self) -> float:
        """Time [s] in the air."""
        return _masked_duration_s(self.airborne, self.t_s)

    def regime_name(self, mask: np.ndarray) -> str:
        """The most common regime among the rows of ``mask``."""
        labels = self.regime[mask]
        if len(labels) == 0:
            return REGIMES[0]
        return REGIMES[int(np.bincount(labels, minlength=len(REGIMES)).argmax())]


def rest_range_reading_m(params: VehicleParams) -> float:
    """The height [m] the firmware reads at rest on the floor (MODEL.md: 0.066 m).

    The range finder's count at the rest distance, clipped at the ADC's top, through the
    firmware's conversion (A.4).
    """
    sens = params.sensors
    distance_cm = 100.0 * params.rest_height_m
    count = sens.range_numerator / (distance_cm + sens.range_offset_cm) - sens.range_count_offset
    count = min(round(count), sens.adc_max_count)
    return (sens.range_numerator / (count + sens.range_count_offset) - sens.range_offset_cm) / 100.0


def load_flight(source: object, params: VehicleParams = NOMINAL) -> Flight:
    """Read and check a recording for analysis.

    Parameters
    ----------
    source : str, path or protocol.recording.Recording
        The recording file, or one already read.
    params : VehicleParams
        The nominal vehicle (for the floor height and sensor limits).

    Returns
    -------
    Flight

    Raises
    ------
    AnalysisError
        Naming the file and line: the basic profile, missing columns, a value the vehicle
        cannot have written or time running backwards (:mod:`analyzer.limits`, checked as the
        file is read), a flight longer than :data:`analyzer.limits.MAX_FLIGHT_S`, or no
        airborne data.
    protocol.errors.RecordingError
        For a file :func:`protocol.recording.read_recording` cannot read.
    """
    from quadgs.protocol.recording import Recording, read_recording

    if isinstance(source, Recording):
        recording = source
    elif isinstance(source, str | os.PathLike):
        recording = read_recording(source, strict=False, check=RowChecks(str(source)))
    else:
        raise AnalysisError(f"cannot analyze a {type(source).__name__}: give a recording's path")
    name = Path(recording.path).name
    n = len(recording)
    if recording.lines is not None and len(recording.lines) == n:
        row_lines = np.asarray(recording.lines, dtype=np.int64)
        header_line = int(row_lines[0]) - 1 if n else 0
    else:
        row_lines = np.arange(n, dtype=np.int64) + 1
        header_line = 0
    where = f"{recording.path} line {header_line}" if header_line else recording.path
    missing = recording.missing_columns(REQUIRED_COLUMNS)
    if missing:
        present = set(recording.analysis_columns())
        if present and present <= {"t_ms", "rx_s", "z", "w"}:
            raise AnalysisError(
                f"{where} (header): a basic-profile recording (height and vertical speed "
                "only); the analysis needs the full profile (attitude, rates, accelerations, "
                "heading, the four PWMs): select profile 1 (PROTOCOL.md) and record again"
            )
        unlabelled = any("format: quadrec/1" in w for w in recording.warnings)
        what = "not a quadrec recording (no '# format: quadrec/1' line) and " if unlabelled else ""
        raise AnalysisError(f"{where} (header): {what}missing columns {', '.join(missing)}")
    col = {c: np.asarray(recording.data[c], dtype=float) for c in REQUIRED_COLUMNS}
    # Rows of basic lines in a full recording (before the profile switched) carry only
    # t_ms, z and w; they are left out. A full row with a hole is an error.
    full_only = [c for c in REQUIRED_COLUMNS if c not in ("t_ms", "z", "w")]
    basic_row = np.all([np.isnan(col[c]) for c in full_only], axis=0)
    if basic_row.any():
        keep = ~basic_row
        col = {c: v[keep] for c, v in col.items()}
        row_lines = row_lines[:n][keep]
        n = int(keep.sum())
    row_lines = row_lines[:n]
    # Already checked block by block if read here; a Recording given read is checked now.
    check_rows(recording.path, col, row_lines)
    if n < 2:
        raise AnalysisError(f"{recording.path}: only {n} rows; the analysis needs at least 10 s")
    t_ms = col["t_ms"].astype(np.int64)
    span_s = (t_ms[-1] - t_ms[0]) / 1000.0
    if span_s < 10.0:
        raise AnalysisError(
            f"{recording.path}: only {n} rows ({span_s:.1f} s); the analysis needs at least 10 s"
        )
    period_ms = float(np.median(np.diff(t_ms)))
    if period_ms > 30.0:
        # Measured: with every other tick (a divider of 2) and the missing PWM interpolated,
        # 4 of 20 no-effect flights got a false finding in the height channel.
        raise AnalysisError(
            f"{where} (header): rows are {period_ms:.0f} ms apart (a telemetry divider above "
            "1?); the analysis replays every PWM the firmware wrote and needs every 20 ms "
            "tick (divider 1, 115200 baud)"
        )
    warnings = list(recording.warnings)
    missing = int(np.sum(np.round(np.diff(t_ms) / 20.0) - 1))
    if missing > 0:
        warnings.append(
            f"{name}: {missing} ticks missing ({100 * missing / (n + missing):.1f} %); the PWM "
            "written at each was interpolated from the rows beside it"
        )
    t_s = t_ms / 1000.0
    pwm = np.stack([col[f"pwm{i}"] for i in range(1, 5)], axis=1)
    motors_on = pwm.max(axis=1) > 0
    armed = col["armed"] > 0.5
    z = col["z"]
    # A range finder reading high (an offset above the nominal count's clip) lifts every
    # reading: the vehicle sitting on its feet with the motors spinning up read 0.088 m for a
    # 3 cm offset and counted as flying, where the model's fall the floor stops swamped the
    # height channel. The floor is what the range read before the motors first started.
    first_on = int(np.argmax(motors_on)) if motors_on.any() else n
    floor_excess_m = 0.0
    if first_on > 0:
        floor_excess_m = max(0.0, float(np.median(z[:first_on])) - rest_range_reading_m(params))
    # Clear of the floor: the lowest foot (under a motor, d_feet out, h_feet below the centre
    # of mass) above it with a margin, so that a tilted low hover's touching foot is out too.
    ground = params.ground
    height = (z - floor_excess_m) * np.cos(col["phi"]) * np.cos(col["theta"])
    lean = np.maximum(np.abs(np.sin(col["phi"])), np.abs(np.sin(col["theta"])))
    lowest_foot = height - ground.feet_below_com_m - ground.feet_from_centre_m * lean
    airborne = armed & motors_on & (z - floor_excess_m > AIRBORNE_ABOVE_M) & (lowest_foot > 0.02)
    airborne = _drop_short_runs(airborne, t_s, 0.5)
    airborne_s = _masked_duration_s(airborne, t_s)
    if airborne_s < 10.0:
        raise AnalysisError(
            f"{recording.path}: only {airborne_s:.1f} s airborne; the analysis "
            "needs at least 10 s of flight (armed, motors on, off the floor)"
        )
    stopped_since = _time_since_true_start(~motors_on, t_s)
    at_rest = (~motors_on) & (stopped_since >= 1.0) & (z < REST_BELOW_M)
    flight = Flight(
        name=name,
        t_s=t_s,
        t_ms=t_ms,
        pwm_us=pwm,
        col=col,
        airborne=airborne,
        at_rest=at_rest,
        range_update=_range_updates(z, t_ms),
        regime=_regimes(col, t_s, airborne),
        lines=row_lines,
        warnings=tuple(warnings),
    )
    return flight


def _masked_duration_s(mask: np.ndarray, t_s: np.ndarray) -> float:
    """Time [s] covered by the rows in ``mask``, each row standing for the step to the next."""
    step = np.diff(t_s, append=t_s[-1] + np.median(np.diff(t_s)))
    return float(np.sum(np.minimum(step, MAX_GAP_S * 2)[mask]))


def _drop_short_runs(mask: np.ndarray, t_s: np.ndarray, min_s: float) -> np.ndarray:
    out = mask.copy()
    for start, stop in runs(mask):
        if t_s[stop - 1] - t_s[start] < min_s:
            out[start:stop] = False
    return out


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges ``[start, stop)`` where ``mask`` is true."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _time_since_true_start(mask: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    since = np.full(len(mask), -1.0)
    for start, stop in runs(mask):
        since[start:stop] = t_s[start:stop] - t_s[start]
    return since


def _range_updates(z: np.ndarray, t_ms: np.ndarray) -> np.ndarray:
    """Ticks at which the firmware read the range finder (every other tick).

    The reading is held between reads, so the parity of the tick number at which the value
    changes most often is the read phase.
    """
    tick = np.round((t_ms - t_ms[0]) / 20.0).astype(np.int64)
    changed = np.concatenate([[True], np.diff(z) != 0])
    score = [int(np.sum(changed & (tick % 2 == parity))) for parity in (0, 1)]
    if min(score) > 0.6 * max(score):
        # No clear phase (a divider, or a firmware that reads every tick): use the changes.
        return changed
    return tick % 2 == int(np.argmax(score))


def _regimes(col: dict[str, np.ndarray], t_s: np.ndarray, airborne: np.ndarray) -> np.ndarray:
    z = col["z"]
    z_ref = col["z_ref"]
    regime = np.zeros(len(t_s), dtype=np.int64)
    tilt_ref = np.maximum(np.abs(col["phi_ref"]), np.abs(col["theta_ref"]))
    ref_change = np.concatenate([[0.0], np.abs(np.diff(z_ref))]) > 1e-6
    last_change = np.full(len(t_s), -np.inf)
    idx = np.flatnonzero(ref_change)
    if len(idx):
        pos = np.searchsorted(idx, np.arange(len(t_s)), side="right") - 1
        ok = pos >= 0
        last_change[ok] = t_s[idx[pos[ok]]]
    for start, stop in runs(airborne):
        seg = slice(start, stop)
        ts = t_s[seg]
        reached = np.flatnonzero(np.abs(z[seg] - z_ref[seg]) < 0.05)
        takeoff_end = ts[reached[0]] if len(reached) else ts[-1]
        takeoff_end = min(takeoff_end, ts[0] + 3.0)
        lab = np.where(z[seg] < LOW_HOVER_BELOW_M, 2, 3)
        manoeuvre = (tilt_ref[seg] > np.radians(0.5)) | (t_s[seg] - last_change[seg] < 2.0)
        lab = np.where(manoeuvre, 4, lab)
        landing = (z_ref[seg] <= 0.16) | (ts > ts[-1] - 1.5)
        lab = np.where(landing & (ts > takeoff_end), 5, lab)
        lab = np.where(ts <= takeoff_end, 1, lab)
        regime[seg] = lab
    return regime
