"""Take-off, hover and landing of an imported flight (a :class:`FlightTable`).

The height comes from the best source the log has that covers the whole flight (motion
capture, the position estimate, the range finder, the barometer, in that order: a range
finder saturates high up); the flight stack's own landed flag is
not trusted alone, since the old ArduPilot logs record only the take-off event. Airborne is
the height above the ground level (the low percentile of the log's heights) beyond a margin
that suits the source's noise; a hover is a stretch of at least :data:`MIN_HOVER_S` airborne
with little vertical and horizontal speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadgs.importers.table import FlightTable, Series

#: Height sources in order of preference: channel, sign, margin [m] above ground to count as
#: airborne (a barometer drifts by decimetres, motion capture by millimetres).
HEIGHT_SOURCES: tuple[tuple[str, float, float], ...] = (
    ("height_mocap_m", 1.0, 0.15),
    ("position_ned_m", -1.0, 0.3),
    ("height_range_m", 1.0, 0.25),
    ("height_baro_m", 1.0, 1.0),
)
#: A height source must cover this share of the log's span (a GPS that gets its fix after
#: the take-off does not).
MIN_COVER = 0.95
#: Shortest hover [s] worth naming.
MIN_HOVER_S = 3.0
#: Vertical speed [m/s] below which the vehicle is holding height.
HOVER_VZ_MPS = 0.25
#: Horizontal speed [m/s] below which the vehicle is holding position.
HOVER_VXY_MPS = 0.5
#: Airborne stretches shorter than this [s] are a hop or noise.
MIN_AIRBORNE_S = 1.0
#: A landing shorter than this [s] between two airborne stretches is a bounce, not two
#: flights (ArduCopter's octo text log: 0.8 s on the floor with the throttle cut at 158.7 s).
BOUNCE_S = 2.0
#: The span [s] at each end of the log whose median is that end's height.
END_S = 2.0
#: The heights are smoothed over this span [s] before differentiating.
SMOOTH_S = 1.0
#: Share of the airborne margin at which a take-off or a landing is placed, once the margin
#: has shown the vehicle in the air.
EDGE_SHARE = 0.25
#: Share of the airborne margin that a powered run stays airborne above until it lands: a
#: hover at 0.25 m on a position estimate (0.3 m margin) or at 0.8 m on a barometer (1 m) is
#: flown, while a research stack's motors, commanded near hover on the floor after touching
#: down, leave its motion capture a few centimetres up, not half its 0.15 m.
LOW_HOVER_SHARE = 0.5
#: Vertical speed [m/s] of a climb that a take-off is traced back along (a height that sits
#: a few centimetres off the floor while the motors spool up does not rise).
CLIMB_MPS = 0.1
#: Mean motor (or collective) command [0-1] below which the motors count as idle or stopped
#: (the flight locator and the identified vehicle use the same line).
REST_COMMAND = 0.15
#: A range finder that reads more than this [m] higher at rest than under power is out of
#: its range on the ground (a sonar too close to the floor reads its maximum).
RANGE_INVERTED_M = 0.5
#: Span [s] of the running median of the barometer's offset from the range finder: its drift
#: is slow (temperature, weather), a prop-wash step or a range finder's glitch is not.
DRIFT_SPAN_S = 30.0
#: Narrowest half span [s] of that running median, at the ends of the readings.
DRIFT_END_S = 2.0
#: Fewest in-range range-finder readings that can measure the barometer's drift.
DRIFT_MIN_SAMPLES = 50
#: Readings within this [m] of a range finder's shortest are at its minimum range.
RANGE_FLOOR_M = 0.05
#: A barometer further than this [m] from the range finder, past its drift, is off by a step.
BARO_STEP_M = 1.0
#: Samples this close [s] to a barometer's step are not trusted either (it is smoothed and
#: differentiated over about a second).
BARO_STEP_WIDEN_S = 1.0
#: A range finder at its minimum range for longer than this [s] is on the floor.
FLOOR_STILL_S = 3.0
#: Readings within this [m] of a range finder's highest are at its top, out of its reach.
RANGE_TOP_M = 0.1
#: A range finder at its top for this long [s] is out of its reach there (not one echo).
RANGE_TOP_S = 1.0
#: A sample is in the range finder's view when one of its readings is this close [s].
RANGE_GAP_S = 0.15
#: Shortest run [s] of in-range readings that counts: a hop or a take-off attempt gives a
#: sonar a few seconds of echoes off the vehicle's own legs and the prop wash.
DRIFT_RUN_S = 10.0
#: A barometer that drifts less than this [m] over the flight is left as it is.
DRIFT_SAID_M = 0.5


@dataclass(frozen=True)
class Phases:
    """Where the flight is in the air.

    Attributes
    ----------
    height_source : str
        The channel used (``"height_mocap_m"``, ...), or ``""`` when the log has no height
        that covers the flight.
    t_s : numpy.ndarray
        Times [s] of the height samples.
    height_m : numpy.ndarray
        Height above the ground level [m].
    airborne : numpy.ndarray
        bool per sample.
    takeoff_s : float or None
        When the first airborne stretch starts; None if the log starts in the air.
    landing_s : float or None
        When the last airborne stretch ends; None if the log ends in the air.
    levels : tuple of (float, float)
        Windows [s] holding height (level flight or hover), at least :data:`MIN_HOVER_S`.
    hovers : tuple of (float, float)
        Windows [s] holding height and position.
    ground_m : tuple of float
        The ground level [m] of the source at the start and at the end (a barometer drifts:
        the level in between is interpolated).
    no_height_reason : str
        Why no height source was used (``""`` when one was): none in the log, or which
        heights there are and how little of the flight they cover.
    height_note : str
        What was done to the height before use (a barometer's drift taken off), or ``""``.
    margin_m : float
        The height [m] above the ground past which the source counts as airborne (see
        :data:`HEIGHT_SOURCES`); 0 without a height.
    flights : tuple of (float, float)
        Take-off and landing [s] of each flight: the airborne stretches, those the motors
        never came to rest between (a dip under the margin is no landing) or less than
        :data:`BOUNCE_S` apart taken as one.
    """

    height_source: str
    t_s: np.ndarray
    height_m: np.ndarray
    airborne: np.ndarray
    takeoff_s: float | None
    landing_s: float | None
    levels: tuple[tuple[float, float], ...]
    hovers: tuple[tuple[float, float], ...]
    ground_m: tuple[float, float]
    no_height_reason: str = ""
    height_note: str = ""
    margin_m: float = 0.0
    flights: tuple[tuple[float, float], ...] = ()

    @property
    def airborne_s(self) -> float:
        """Time [s] in the air."""
        if len(self.t_s) < 2:
            return 0.0
        step = np.diff(self.t_s, append=self.t_s[-1])
        return float(np.sum(step[self.airborne]))

    def airborne_at(self, t_s: np.ndarray) -> np.ndarray:
        """Whether the vehicle is in the air at each of ``t_s`` [s], by the height sample at
        or last before it (the first one before the height starts): the one airborne
        definition every other channel is read against. All False without a height.

        Parameters
        ----------
        t_s : numpy.ndarray
            Times [s] on the log's clock.

        Returns
        -------
        numpy.ndarray
            bool, one per time.
        """
        t_s = np.asarray(t_s, float)
        if not len(self.t_s):
            return np.zeros(t_s.shape, bool)
        k = np.clip(np.searchsorted(self.t_s, t_s, side="right") - 1, 0, len(self.t_s) - 1)
        return self.airborne[k]

    def airborne_until(self, t_s: np.ndarray) -> np.ndarray:
        """Seconds [s] in the air from the start of the log up to each of ``t_s`` [s]: the
        difference of two is the airborne time between them (of the same definition as
        :attr:`airborne_s`, whatever gap a sparse channel leaves between its samples)."""
        t_s = np.asarray(t_s, float)
        if len(self.t_s) < 2:
            return np.zeros(t_s.shape)
        step = np.diff(self.t_s)
        done = np.concatenate([[0.0], np.cumsum(np.where(self.airborne[:-1], step, 0.0))])
        return np.interp(t_s, self.t_s, done)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _rate(t_s: np.ndarray, x: np.ndarray, span_s: float) -> np.ndarray:
    """Rate of change [unit/s]: the mean over the next half span minus the mean over the last
    half span, divided by the time between their centres (safe on repeated times)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    ct = np.concatenate([[0.0], np.cumsum(t_s)])
    lo = np.searchsorted(t_s, t_s - span_s / 2, side="left")
    mid = np.arange(len(t_s)) + 1
    hi = np.searchsorted(t_s, t_s + span_s / 2, side="right")
    n_before = np.maximum(mid - lo, 1)
    n_after = np.maximum(hi - mid + 1, 1)
    x_before = (c[mid] - c[lo]) / n_before
    x_after = (c[hi] - c[mid - 1]) / n_after
    t_before = (ct[mid] - ct[lo]) / n_before
    t_after = (ct[hi] - ct[mid - 1]) / n_after
    dt = t_after - t_before
    return np.where(dt > 1e-9, (x_after - x_before) / np.maximum(dt, 1e-9), 0.0)


def _smooth(t_s: np.ndarray, x: np.ndarray, span_s: float) -> np.ndarray:
    """Centred moving mean over ``span_s`` [s] on an uneven time base."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    lo = np.searchsorted(t_s, t_s - span_s / 2, side="left")
    hi = np.searchsorted(t_s, t_s + span_s / 2, side="right")
    return (c[hi] - c[lo]) / np.maximum(hi - lo, 1)


def _flight_span_s(table: FlightTable) -> tuple[float, float]:
    """The span [s] a height must cover: the armed time where the log says when it was armed
    (an estimator often starts publishing after the log does, while still disarmed), else
    the whole log."""
    lo, hi = table.span_s
    if "armed" in table:
        armed = table["armed"]
        on = np.flatnonzero(np.asarray(armed.values, bool))
        if on.size:
            last = on[-1] + 1
            end = hi if last >= len(armed.t_s) else float(armed.t_s[last])
            return float(armed.t_s[on[0]]), end
    return lo, hi


def motor_command(table: FlightTable) -> tuple[np.ndarray, np.ndarray] | None:
    """Times [s] and mean command [0-1] of the motors (or the collective), or None."""
    for name in ("motor_cmd", "collective_cmd"):
        if name in table:
            series = table[name]
            values = np.asarray(series.values, float)
            return series.t_s, values.mean(axis=1) if values.ndim == 2 else values
    return None


def untrusted_range_finder(table: FlightTable) -> str:
    """Why the log's range finder cannot give the height ("" when it can): it reads higher
    with the motors at rest, on the ground, than under power, in the air."""
    command = motor_command(table)
    if "height_range_m" not in table or command is None:
        return ""
    series = table["height_range_m"]
    ok = np.isfinite(series.values)
    if ok.sum() < 10:
        return ""
    t, h = series.t_s[ok], series.values[ok].astype(float)
    powered = np.interp(t, *command) > REST_COMMAND
    if powered.all() or not powered.any():
        return ""
    at_rest, flying = float(np.median(h[~powered])), float(np.median(h[powered]))
    if at_rest <= flying + RANGE_INVERTED_M:
        return ""
    return (
        f"{series.source} reads higher with the motors at rest (median {at_rest:.2f} m) than "
        f"under power ({flying:.2f} m): out of its range on the ground, so not used as the height"
    )


def _running_median(t_s: np.ndarray, x: np.ndarray, span_s: float) -> np.ndarray:
    """Median of ``x`` over ``span_s`` [s] centred on each sample, the span narrowed near
    the ends so it stays centred (a one-sided window lags a trend by half its span), and
    samples thinned to at most one in ten per window (fast on long logs)."""
    half = np.clip(np.minimum(t_s - t_s[0], t_s[-1] - t_s), DRIFT_END_S, span_s / 2)
    lo = np.searchsorted(t_s, t_s - half, side="left")
    hi = np.searchsorted(t_s, t_s + half, side="right")
    return np.array(
        [np.median(x[a : b : max(1, (b - a) // 10)]) for a, b in zip(lo, hi, strict=True)]
    )


def range_in_range(
    table: FlightTable, with_floor: bool = False
) -> tuple[np.ndarray, np.ndarray] | None:
    """Times [s] and readings [m] of a range finder that :func:`untrusted_range_finder` sets
    aside, where it reads in its range: under power and clearly below what it reads at rest
    (in the air it measures; on the floor it reads its maximum), in runs of at least
    :data:`DRIFT_RUN_S`; readings at its minimum range only ``with_floor``, and then only
    between two longer readings less than :data:`FLOOR_STILL_S` apart from it. None when the
    log has no such range finder."""
    command = motor_command(table)
    if command is None or not untrusted_range_finder(table):
        return None
    series = table["height_range_m"]
    t, h = series.t_s, np.asarray(series.values, float)
    powered = np.interp(t, *command) > REST_COMMAND
    at_rest = float(np.nanmedian(h[~powered]))
    ok = powered & np.isfinite(h) & (h < at_rest - RANGE_INVERTED_M)
    if not ok.any():
        return None
    # At its shortest reading a range finder is at or inside its minimum range (a sonar's
    # 20 cm): the vehicle may sit on the floor under power there, where prop wash moves the
    # barometer by metres.
    above = h > float(np.min(h[ok])) + RANGE_FLOOR_M
    if with_floor:
        # A hover at the sonar's minimum range reads its minimum now and then; a vehicle on
        # the floor reads it for seconds on end.
        lifted = t[ok & above]
        if lifted.size:
            k = np.searchsorted(lifted, t)
            before = t - lifted[np.maximum(k - 1, 0)]
            after = lifted[np.minimum(k, lifted.size - 1)] - t
            ok &= above | ((before >= 0) & (before < FLOOR_STILL_S) & (after < FLOOR_STILL_S))
        else:
            ok &= above
    else:
        ok &= above
    for a, b in _runs(ok):
        if t[b - 1] - t[a] < DRIFT_RUN_S:
            ok[a:b] = False
    if ok.sum() < DRIFT_MIN_SAMPLES:
        return None
    return t[ok], h[ok]


def baro_height(table: FlightTable) -> tuple[Series, str] | None:
    """The barometric height less its drift, where the log's range finder measures it, and
    the words for it; None without a barometer.

    A barometer wanders by metres over a long flight (an ArduCopter 3.0 log's climbed 5 m
    while its sonar held the vehicle within 1.5 m of the floor). Where a range finder is set
    aside as the height only because it reads out of range on the floor, its in-air readings
    still measure the barometer's offset; the offset's running median over
    :data:`DRIFT_SPAN_S` is the drift (held at its first and last value outside the readings)
    and is taken off. The floor is assumed level.
    """
    if "height_baro_m" not in table:
        return None
    baro = table["height_baro_m"]
    readings = range_in_range(table)
    if readings is None:
        return baro, ""
    t_r, h_r = readings
    values = np.asarray(baro.values, float)
    ok = np.isfinite(values)
    offset = np.interp(t_r, baro.t_s[ok], values[ok]) - h_r
    drift = _running_median(t_r, offset, DRIFT_SPAN_S)
    correction = np.interp(baro.t_s, t_r, drift) - drift[0]
    change = float(np.ptp(drift))
    if change < DRIFT_SAID_M:
        return baro, ""
    rangefinder = table["height_range_m"].source
    words = f"{baro.source} less its drift against {rangefinder}"
    series = Series(baro.t_s, values - correction, words)
    return series, (
        f"{baro.source} drifts {change:.1f} m against {rangefinder}'s "
        f"in-air readings over the flight ({t_r[0]:.0f}-{t_r[-1]:.0f} s): the barometric "
        "height is taken less that drift"
    )


def baro_disturbed(table: FlightTable, t_s: np.ndarray) -> np.ndarray:
    """bool per time ``t_s`` [s]: the barometer is off by a step there, not by its drift:
    within :data:`BARO_STEP_WIDEN_S` of where its drift-corrected height (:func:`baro_height`)
    and the range finder's in-range reading differ by more than :data:`BARO_STEP_M` (the
    prop wash of a vehicle close to the floor moves a barometer by metres). All False where
    the log has no such range finder to tell."""
    out = np.zeros(len(t_s), bool)
    corrected = baro_height(table)
    readings = range_in_range(table, with_floor=True)
    if corrected is None or readings is None or not corrected[1]:
        return out
    baro = corrected[0]
    t_r, h_r = readings
    values = np.asarray(baro.values, float)
    ok = np.isfinite(values)
    gap = np.abs(np.interp(t_r, baro.t_s[ok], values[ok]) - h_r)
    # The offset left after the drift is the floor's distance to the range finder's zero.
    step = gap - np.median(gap) > BARO_STEP_M
    steps = t_r[step]
    if steps.size == 0:
        return out
    k = np.clip(np.searchsorted(steps, t_s), 1, max(1, len(steps) - 1))
    near = np.minimum(np.abs(steps[k] - t_s), np.abs(steps[k - 1] - t_s))
    return near <= BARO_STEP_WIDEN_S


def height_order(table: FlightTable) -> list[str]:
    """The height channels in order of trust for this log: :data:`HEIGHT_SOURCES`, with a
    position that is a GPS receiver's own altitude (ArduPilot's GPS rows, no estimator
    behind it) moved after the barometer: its altitude wanders by metres where the
    barometer's wanders by decimetres (a bench test's GPS sank 55 m while its barometer
    stayed within 0.2 m)."""
    names = [name for name, _, _ in HEIGHT_SOURCES]
    if "position_ned_m" in table and table["position_ned_m"].source.startswith("GPS."):
        names.remove("position_ned_m")
        names.append("position_ned_m")
    return names


def _height_source(table: FlightTable) -> tuple[tuple[str, float, float] | None, str]:
    """The first height of :func:`height_order` the log has over the whole flight, or None
    and why none is."""
    lo, hi = _flight_span_s(table)
    short = []
    bad_range = untrusted_range_finder(table)
    by_name = {name: (name, sign, margin) for name, sign, margin in HEIGHT_SOURCES}
    for name, sign, margin in (by_name[n] for n in height_order(table)):
        if name not in table or (name == "height_range_m" and bad_range):
            continue
        series = table[name]
        values = series.values[:, 2] if series.values.ndim == 2 else series.values
        ok = np.isfinite(values)
        if ok.sum() < 10:
            short.append(f"{name} has {int(ok.sum())} samples")
            continue
        t = series.t_s[ok]
        covered = max(0.0, min(t[-1], hi) - max(t[0], lo))
        if covered >= MIN_COVER * (hi - lo):
            return (name, sign, margin), ""
        short.append(f"{name} covers {t[0]:.1f}-{t[-1]:.1f} s")
    if not short:
        return None, "the log has no height"
    return None, (
        f"no height covers {100 * MIN_COVER:.0f} % of the flight ({lo:.1f}-{hi:.1f} s): "
        + "; ".join(short)
    )


def locate_phases(table: FlightTable) -> Phases:
    """Find take-off, hovers and landing in an imported flight.

    Parameters
    ----------
    table : FlightTable
        The imported log.

    Returns
    -------
    Phases
        With ``height_source == ""`` and nothing airborne when the log has no height.
    """
    source, reason = _height_source(table)
    if source is None:
        empty = np.zeros(0)
        return Phases("", empty, empty, np.zeros(0, bool), None, None, (), (), (0.0, 0.0), reason)
    name, sign, margin = source
    series = table[name]
    drift_note = ""
    if name == "height_baro_m":
        series, drift_note = baro_height(table)  # type: ignore[misc]
    values = series.values[:, 2] if series.values.ndim == 2 else series.values
    ok = np.isfinite(values)
    t = series.t_s[ok]
    h = sign * values[ok].astype(float)
    command = motor_command(table)
    rest = None
    if drift_note and command is not None:
        rest = np.interp(t, *command) <= REST_COMMAND
    ground = _ground(t, h, margin, rest)
    height = h - ground
    smooth = _smooth(t, height, SMOOTH_S)
    airborne = smooth > margin
    powered = None if command is None else np.interp(t, *command) > REST_COMMAND
    climbing = _rate(t, height, SMOOTH_S) > CLIMB_MPS
    airborne = _widen(airborne, (smooth > EDGE_SHARE * margin) & climbing, powered)
    if powered is not None:
        airborne = _extend(airborne, (smooth > LOW_HOVER_SHARE * margin) & powered)
    readings = range_in_range(table, with_floor=True) if drift_note else None
    if readings is not None:
        # Off the floor wherever the range finder reads in its range: a barometer's noise
        # hides a hover at half a metre.
        k = np.clip(np.searchsorted(readings[0], t), 1, len(readings[0]) - 1)
        gap = np.minimum(np.abs(readings[0][k] - t), np.abs(readings[0][k - 1] - t))
        airborne |= gap < RANGE_GAP_S
    if powered is not None and "landed" in table and len(table["landed"]):
        # Motors at rest while the stack's own land detector says landed: on the floor,
        # whatever a drifting height says (each alone is not trusted).
        flag = table["landed"]
        k = np.searchsorted(flag.t_s, t, side="right") - 1
        said = np.where(k >= 0, np.asarray(flag.values, float)[np.maximum(k, 0)] > 0.5, False)
        airborne &= ~(said & ~powered)
    for a, b in _runs(airborne):
        # Nothing flies on motors at rest: a position estimate that sinks a metre on the
        # ground while the motors idle (PX4's sample_log_small.ulg, a VTOL on the ground
        # at 0.05-0.08 with its barometer flat) is no flight. A whole run is judged, so
        # a VTOL's forward flight on its pusher, hover motors stopped, still counts.
        unpowered = powered is not None and not powered[a:b].any()
        if t[b - 1] - t[a] < MIN_AIRBORNE_S or unpowered:
            airborne[a:b] = False
    runs = _runs(airborne)
    flights: list[list[int]] = []
    for a, b in runs:
        gap = slice(flights[-1][1], a) if flights else slice(0, 0)
        if flights and (powered is None or powered[gap].all() or t[a] - t[gap][0] < BOUNCE_S):
            flights[-1][1] = b
        else:
            flights.append([a, b])
    takeoff = landing = None
    if runs:
        takeoff = None if runs[0][0] == 0 else float(t[runs[0][0]])
        landing = None if runs[-1][1] == len(t) else float(t[runs[-1][1] - 1])
    vz = _rate(t, height, SMOOTH_S)
    still = airborne & (np.abs(vz) < HOVER_VZ_MPS)
    if "position_ned_m" in table:
        p = table["position_ned_m"]
        good = np.all(np.isfinite(p.values[:, :2]), axis=1)
        if good.sum() >= 10:
            vx = _rate(p.t_s[good], p.values[good, 0].astype(float), SMOOTH_S)
            vy = _rate(p.t_s[good], p.values[good, 1].astype(float), SMOOTH_S)
            still &= np.interp(t, p.t_s[good], np.hypot(vx, vy)) < HOVER_VXY_MPS
    level = airborne & (np.abs(vz) < HOVER_VZ_MPS)
    if name == "height_range_m":
        # A range finder at its top reads no further: flat there while the vehicle climbs
        # on (ArduPilot's helicopter log: 6.4 m for 12 s while its barometer rose to 10 m),
        # which is no height hold.
        at_top = h >= float(np.max(h)) - RANGE_TOP_M
        top_s = float(np.sum(np.diff(t, append=t[-1])[at_top]))
        if top_s >= RANGE_TOP_S:
            level &= ~at_top
            still &= ~at_top
            drift_note = (
                f"{series.source} reads its top, {float(np.max(h)):.1f} m, for {top_s:.0f} s: "
                "out of its reach, so no height hold is placed at its top"
            )
    return Phases(
        height_source=name,
        t_s=t,
        height_m=height,
        airborne=airborne,
        takeoff_s=takeoff,
        landing_s=landing,
        levels=_windows(t, level),
        hovers=_windows(t, still),
        ground_m=(float(ground[0]), float(ground[-1])),
        height_note=drift_note,
        margin_m=margin,
        flights=tuple((float(t[a]), float(t[b - 1])) for a, b in flights),
    )


def _widen(airborne: np.ndarray, off_floor: np.ndarray, powered: np.ndarray | None) -> np.ndarray:
    """Each airborne run stretched back over the climb that led to it (``off_floor``: past
    a quarter of the margin and rising) while the motors ran: the margin a
    barometer needs puts its crossing seconds into a climb (ArduCopter 3.1's
    mechanical_fail.log crossed 1 m 3 s after the attitude showed it free of the floor).
    Not on to the landing: the floor there can sit centimetres off the level the log
    started on, where a research stack keeps its motors commanded after touching down."""
    out = airborne.copy()
    ok = off_floor if powered is None else off_floor & powered
    for a, _ in _runs(airborne):
        while a > 0 and ok[a - 1] and not out[a - 1]:
            a -= 1
            out[a] = True
    return out


def _extend(airborne: np.ndarray, held: np.ndarray) -> np.ndarray:
    """Each airborne run stretched on over the samples after it that are ``held`` (powered,
    past a lower line): a low hover before a landing is still flight. Not back before a
    take-off: a position estimate creeps up centimetres while the motors spool up on the
    floor (PX4's events sample rose from 0.13 to 0.18 m before it left the floor at 19.1 s)
    and prop wash can lift a barometer there, while the climb that leaves the floor is
    traced by :func:`_widen`."""
    out = airborne.copy()
    for _, b in _runs(airborne):
        while b < len(out) and held[b] and not out[b]:
            out[b] = True
            b += 1
    return out


def _windows(t: np.ndarray, mask: np.ndarray) -> tuple[tuple[float, float], ...]:
    return tuple(
        (float(t[a]), float(t[b - 1])) for a, b in _runs(mask) if t[b - 1] - t[a] >= MIN_HOVER_S
    )


def _ground(
    t: np.ndarray, h: np.ndarray, margin: float, rest: np.ndarray | None = None
) -> np.ndarray:
    """Ground level [m] per sample: the level of each end of the log that is on the ground,
    interpolated in time between them. An end is on the ground where it is near the lowest
    heights or, given ``rest`` (for a height whose drift is taken off), where the motors
    rest there, before the first or after the last powered sample: a barometer under prop
    wash on the floor reads metres low, so the lowest heights alone mislead."""
    low, high = np.percentile(h, [2, 98])
    on_ground_below = low + max(margin, 0.2 * (high - low))
    powered = np.flatnonzero(~rest) if rest is not None else np.zeros(0, int)
    ends: list[float | None] = []
    for end, sel in enumerate((t <= t[0] + END_S, t >= t[-1] - END_S)):
        idle = np.zeros(len(t), bool)
        if powered.size:
            idle = np.arange(len(t)) < powered[0] if end == 0 else np.arange(len(t)) > powered[-1]
        if idle.sum() >= 3:
            ends.append(float(np.median(h[idle])))
            continue
        level = float(np.median(h[sel]))
        ends.append(level if level < on_ground_below else None)
    start, end = ends
    if start is not None and end is not None:
        return start + (end - start) * (t - t[0]) / max(t[-1] - t[0], 1e-9)
    return np.full(len(t), start if start is not None else end if end is not None else low)
