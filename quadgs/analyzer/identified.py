"""A vehicle that is not the thesis vehicle, identified from its own log.

An imported flight table (:mod:`quadgs.importers.table`) is put on the motor command's time
base (:class:`Samples`); :func:`identify` fits the nominal model a pilot would assume for a
healthy vehicle of that frame: the rotor speed follows the command with a first-order lag,
thrust goes with the square of the speed and is the same for every motor
(``specific thrust = k * sum(u_lag^2)``), the moments come from the frame geometry, and the
attitude responds to the commanded moments with one gain per axis. What a healthy vehicle
would not do (a weak motor, a battery sagging, a heavier vehicle than the reference, ground
effect, drag) is left out on purpose: :mod:`quadgs.analyzer.identified_effects` offers
those to the selection.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.signal import lfilter

from quadgs.analyzer.errors import AnalysisError
from quadgs.importers.phases import (
    BARO_STEP_M,
    REST_COMMAND,
    baro_disturbed,
    baro_height,
    height_order,
    untrusted_range_finder,
)
from quadgs.importers.table import CHANNEL_SPECS, FlightTable
from quadgs.simulator.multirotor import FRAME_OF_MOTORS, frame_geometry

G_MPS2 = 9.80665
#: Candidate rotor-speed time constants [s] of the lag fit.
LAG_GRID_S = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.1)
#: Attitude error [deg] past which a vehicle running a motor flat out has lost control.
LOST_CONTROL_DEG = 30.0
#: Shortest spell [s] of such an error that counts as control lost (not a gust or a flip
#: the pilot asked for).
LOST_CONTROL_S = 0.5
#: A command within this fraction of the highest the log shows counts as at the top, for a
#: stack whose output range stops short of 1 (ArduCopter's THR_MAX, MOT_SPIN_MAX).
AT_TOP_FRACTION = 0.98
#: Highest command [0-1] that can be taken for a stack's top (below it, nothing ran flat out).
TOP_AT_LEAST = 0.85
#: Height above the resting level [m] from which the vehicle counts as airborne.
AIRBORNE_ABOVE_M = 0.08
#: Time [s] left out at each end of an airborne stretch: the floor's push at take-off and
#: touch-down reaches the specific thrust through the derivative filters.
CONTACT_MARGIN_S = 0.5


@dataclass(frozen=True)
class Geometry:
    """Where the motors are and which way their reaction torque turns the body.

    Attributes
    ----------
    xy : numpy.ndarray
        ``(M, 2)`` motor positions forward and right, over the mean arm length [-].
    yaw_sign : numpy.ndarray
        ``(M,)`` +1 where the motor's reaction torque yaws the body clockwise seen from above
        (+z in FRD), that is a counter-clockwise rotor.
    source : str
        Where the geometry came from.
    """

    xy: np.ndarray
    yaw_sign: np.ndarray
    source: str

    @property
    def moment_rows(self) -> np.ndarray:
        """``(3, M)`` roll, pitch and yaw moment of each motor's thrust, in arm units."""
        return np.stack([-self.xy[:, 1], self.xy[:, 0], self.yaw_sign])


@dataclass(frozen=True)
class Samples:
    """An imported flight on the motor command's time base.

    Attributes
    ----------
    t_s : numpy.ndarray
        Sample times [s] in the imported time base.
    u : numpy.ndarray
        ``(n, M)`` motor commands (0-1), the log's numbering.
    height_m : numpy.ndarray
        Height above the resting level [m] (NaN where the log has none).
    thrust_mps2 : numpy.ndarray
        Specific thrust along the body's up axis [m/s^2] (accelerometer, or differentiated
        velocity or height).
    horizontal_mps2 : numpy.ndarray or None
        ``(n, 2)`` body-frame forward and right specific force [m/s^2].
    v_body_mps : numpy.ndarray or None
        ``(n, 2)`` body-frame forward and right velocity [m/s].
    voltage_v : numpy.ndarray or None
        Battery voltage [V].
    airborne : numpy.ndarray
        bool per sample: motors above idle and clear of the floor.
    tilt_deg : numpy.ndarray
        Angle between the body's up axis and the vertical [deg].
    speed_mps : numpy.ndarray
        Horizontal speed [m/s] (zeros where the log has no velocity).
    attitude_error_deg : numpy.ndarray
        Angle between attitude and its setpoint in roll and pitch [deg] (NaN if unknown).
    rates_radps : numpy.ndarray or None
        ``(n, 3)`` body rates [rad/s].
    sources : dict of str to str
        What each derived quantity was computed from.
    warnings : list of str
        What the log lacks and what was assumed instead.
    lost_control : tuple of float, optional
        When control was lost [s] and the largest attitude error from then on [deg]; the
        samples from that time are not ``airborne`` (they are no healthy flight).
    command_top : float, optional
        The stack's highest motor command [0-1] where the log says (:func:`flat_out`).
    """

    t_s: np.ndarray
    u: np.ndarray
    height_m: np.ndarray
    thrust_mps2: np.ndarray
    horizontal_mps2: np.ndarray | None
    v_body_mps: np.ndarray | None
    voltage_v: np.ndarray | None
    airborne: np.ndarray
    tilt_deg: np.ndarray
    speed_mps: np.ndarray
    attitude_error_deg: np.ndarray
    rates_radps: np.ndarray | None
    sources: dict[str, str]
    warnings: list[str]
    lost_control: tuple[float, float] | None = None
    command_top: float | None = None

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.t_s)


def _on(table: FlightTable, name: str, t_s: np.ndarray) -> np.ndarray | None:
    if name not in table:
        return None
    s = table[name]
    if CHANNEL_SPECS[name].unit in ("bool", "code") and len(s):
        # A flag holds its last logged value (NaN before the first).
        k = np.searchsorted(s.t_s, t_s, side="right") - 1
        return np.where(k >= 0, np.asarray(s.values, float)[np.maximum(k, 0)], np.nan)
    if len(s) < 2:
        return None
    v = np.asarray(s.values, float)
    if v.ndim == 1:
        return np.interp(t_s, s.t_s, v)
    return np.stack([np.interp(t_s, s.t_s, v[:, k]) for k in range(v.shape[1])], axis=1)


def _rot(q: np.ndarray) -> np.ndarray:
    """``(n, 3, 3)`` body-to-NED rotations of scalar-first quaternions."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def _euler_rot(e: np.ndarray) -> np.ndarray:
    cr, sr = np.cos(e[:, 0]), np.sin(e[:, 0])
    cp, sp = np.cos(e[:, 1]), np.sin(e[:, 1])
    cy, sy = np.cos(e[:, 2]), np.sin(e[:, 2])
    return np.stack(
        [
            np.stack([cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy], -1),
            np.stack([cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy], -1),
            np.stack([-sp, sr * cp, cr * cp], -1),
        ],
        axis=1,
    )


def _smooth_derivative(t_s: np.ndarray, x: np.ndarray, width_s: float) -> np.ndarray:
    """Slope of a centred moving line fit of ``width_s`` [s]: a low-noise derivative."""
    dt = float(np.median(np.diff(t_s)))
    k = max(1, round(width_s / dt / 2))
    d = np.full_like(x, np.nan, dtype=float)
    d[k:-k] = (x[2 * k :] - x[: -2 * k]) / (t_s[2 * k :] - t_s[: -2 * k])
    return d


def flat_out(
    u: np.ndarray, airborne: np.ndarray, command_top: float | None = None
) -> tuple[np.ndarray, float]:
    """Samples where a motor ran at the top of its command range, and that top [0-1].

    Parameters
    ----------
    u : numpy.ndarray
        ``(n, M)`` motor commands [0-1].
    airborne : numpy.ndarray
        ``(n,)`` bool: the samples judged.
    command_top : float, optional
        The stack's own top [0-1] (ArduCopter's MOT_SPIN_MAX), when the log says: a motor
        pinned there is flat out however far below 1 that is. Else the highest command of
        the log, when it comes within reach of full command (:data:`TOP_AT_LEAST`).

    Returns
    -------
    numpy.ndarray
        ``(n, M)`` bool per sample and motor (all False when no motor reached the top).
    float
        The top [0-1].
    """
    if command_top is not None:
        top = float(command_top)
    else:
        top = float(np.max(u[airborne])) if airborne.any() else 0.0
        if top < TOP_AT_LEAST:
            return np.zeros(u.shape, bool), top
    return airborne[:, None] & (u >= AT_TOP_FRACTION * top), top


def _rates_from_attitude(t_s: np.ndarray, euler_rad: np.ndarray) -> np.ndarray:
    """Body rates [rad/s] from ZYX Euler angles [rad] and their slopes (a log that has the
    attitude but not the gyros, as ArduCopter's older text logs)."""
    phi, theta = euler_rad[:, 0], euler_rad[:, 1]
    d_phi, d_theta, d_psi = (
        np.nan_to_num(_smooth_derivative(t_s, np.unwrap(euler_rad[:, k]), 0.3)) for k in range(3)
    )
    p = d_phi - d_psi * np.sin(theta)
    q = d_theta * np.cos(phi) + d_psi * np.sin(phi) * np.cos(theta)
    r = -d_theta * np.sin(phi) + d_psi * np.cos(phi) * np.cos(theta)
    return np.column_stack([p, q, r])


def samples_of(table: FlightTable) -> Samples:
    """Put an imported flight on the motor command's time base and derive what the analysis
    needs.

    Parameters
    ----------
    table : FlightTable

    Returns
    -------
    Samples

    Raises
    ------
    AnalysisError
        When the log has no per-motor command or no attitude.
    """
    if table.vehicle.not_multirotor is not None:
        raise AnalysisError(
            f"the log is of {table.vehicle.not_multirotor}, not a multirotor: the identified "
            "model (thrust from each motor's command, moments from the frame) does not apply"
        )
    warnings: list[str] = []
    if "motor_cmd" in table:
        cmd = table["motor_cmd"]
    elif "collective_cmd" in table:
        cmd = table["collective_cmd"]
        warnings.append(
            "the log has no per-motor command: the collective command stands for every motor "
            "(no per-motor test)"
        )
    else:
        raise AnalysisError(
            f"{table.path}: the log has neither per-motor nor collective command; a vehicle "
            "cannot be identified"
        )
    t = cmd.t_s
    keep = np.concatenate([[True], np.diff(t) > 0])
    t = t[keep]
    u = np.nan_to_num(np.asarray(cmd.values, float)[keep])
    if u.ndim == 1:
        u = u[:, None]
    sources: dict[str, str] = {"motor command": cmd.source}
    R = None
    if "attitude_q" in table:
        R = _rot(_on(table, "attitude_q", t))
        sources["attitude"] = table["attitude_q"].source
    elif "attitude_rad" in table:
        R = _euler_rot(_on(table, "attitude_rad", t))
        sources["attitude"] = table["attitude_rad"].source
    if R is None:
        raise AnalysisError(f"{table.path}: the log has no attitude estimate")
    tilt = np.degrees(np.arccos(np.clip(R[:, 2, 2], -1.0, 1.0)))

    height = None
    baro_steps = np.zeros(len(t), bool)
    bad_range = untrusted_range_finder(table)
    if bad_range:
        warnings.append(bad_range)
    trust = height_order(table)
    # The range finder first: near the floor, where the height matters most, it is exact.
    for name in ["height_range_m", *(n for n in trust if n != "height_range_m")]:
        h = _on(table, name, t) if not (name == "height_range_m" and bad_range) else None
        if h is None:
            continue
        if name == "height_baro_m":
            baro, drift = baro_height(table)  # type: ignore[misc]
            ok = np.isfinite(baro.values)
            h = np.interp(t, baro.t_s[ok], np.asarray(baro.values, float)[ok])
            if drift:
                warnings.append(drift)
                stepped = baro_disturbed(table, t)
                if stepped.any():
                    baro_steps = stepped
                    warnings.append(
                        f"{baro.source} steps away from the range finder by more than "
                        f"{BARO_STEP_M:g} m (prop wash near the floor) for "
                        f"{float(np.sum(np.diff(t, append=t[-1])[stepped])):.0f} s: those "
                        "samples are left out"
                    )
            sources["height"] = baro.source
            height = h
            break
        if name == "position_ned_m":
            h = -h[:, 2]
        if name == "height_range_m":
            h = h * R[:, 2, 2]
        height = h
        sources["height"] = table[name].source
        break
    if height is None:
        warnings.append("the log has no height: ground effect is not tested")
        height = np.full(len(t), np.nan)
    on = u.mean(axis=1) > REST_COMMAND
    rest_rows = ~on
    rest_level = (
        float(np.nanmedian(height[rest_rows]))
        if rest_rows.any() and np.isfinite(height[rest_rows]).any()
        else float(np.nanmin(height))
    )
    height = height - rest_level

    vel = _on(table, "velocity_ned_mps", t)
    accel = _on(table, "accel_mps2", t)
    horizontal = v_body = None
    speed = np.zeros(len(t))
    if vel is not None:
        v_b = np.einsum("nji,nj->ni", R, vel)
        v_body = v_b[:, :2]
        speed = np.hypot(vel[:, 0], vel[:, 1])
    if accel is not None:
        thrust = -accel[:, 2]
        horizontal = accel[:, :2]
        sources["specific force"] = table["accel_mps2"].source
    elif vel is not None:
        a_ned = np.stack([_smooth_derivative(t, vel[:, k], 0.1) for k in range(3)], axis=1)
        a_ned[:, 2] -= G_MPS2
        f_b = np.einsum("nji,nj->ni", R, a_ned)
        thrust = -f_b[:, 2]
        horizontal = f_b[:, :2]
        sources["specific force"] = "differentiated velocity (the log has no accelerometer)"
        warnings.append(
            "the log has no accelerometer: specific force from the velocity's slope over 0.1 s"
        )
    elif (climb := _on(table, "climb_rate_mps", t)) is not None:
        # The stack's own vertical speed (ArduCopter 3.0's inertial navigation) is a
        # barometer already blended with the accelerometer: one derivative, not two.
        a_up = _smooth_derivative(t, climb, 0.3)
        thrust = (a_up + G_MPS2) / np.maximum(R[:, 2, 2], 0.3)
        source = table["climb_rate_mps"].source
        sources["specific force"] = f"the slope of {source} (no accelerometer, no velocity)"
        warnings.append(
            f"the log has neither accelerometer nor velocity: thrust from the slope of {source}, "
            "the flight stack's own climb rate, over 0.3 s; drag is not tested"
        )
    elif np.isfinite(height).any():
        a_up = _smooth_derivative(t, _smooth_derivative(t, height, 0.3), 0.3)
        thrust = (a_up + G_MPS2) / np.maximum(R[:, 2, 2], 0.3)
        sources["specific force"] = "height differentiated twice (no accelerometer, no velocity)"
        warnings.append(
            "the log has neither accelerometer nor velocity: thrust from the height's "
            "curvature; drag is not tested"
        )
    else:
        raise AnalysisError(f"{table.path}: the log has no accelerometer, velocity or height")

    voltage = _on(table, "battery_v", t)
    if voltage is None:
        warnings.append(
            "the log has no battery voltage: battery sag is tested against the energy drawn"
        )
    airborne = on & np.isfinite(thrust) & ~baro_steps
    landed = _on(table, "landed", t)
    if landed is not None:
        airborne &= ~(landed > 0.5)
    if np.isfinite(height).any():
        airborne &= np.nan_to_num(height, nan=1.0) > AIRBORNE_ABOVE_M
    airborne = _trim_runs(airborne, t, CONTACT_MARGIN_S)
    att_err = np.full(len(t), np.nan)
    sp = _on(table, "attitude_sp_rad", t)
    if sp is not None:
        Rs = _euler_rot(sp)
        cosang = np.clip(np.einsum("ni,ni->n", Rs[:, :, 2], R[:, :, 2]), -1.0, 1.0)
        att_err = np.degrees(np.arccos(cosang))
    # Judged while the motors run, not on the trimmed airborne samples: a tumble ends in
    # the floor within a second, inside the margin trimmed before a touch-down.
    lost = _lost_control(t, u, on, att_err, tilt, table.vehicle.command_top)
    if lost is not None:
        airborne = airborne & (t < lost[0])
    rates = _on(table, "rates_radps", t)
    if rates is None and "attitude_rad" in table:
        rates = _rates_from_attitude(t, _on(table, "attitude_rad", t))
        sources["body rates"] = f"the slope of {table['attitude_rad'].source}"
        warnings.append("the log has no body rates: they are the attitude's slope over 0.3 s")
    return Samples(
        t_s=t,
        u=u,
        height_m=height,
        thrust_mps2=np.nan_to_num(thrust),
        horizontal_mps2=horizontal,
        v_body_mps=v_body,
        voltage_v=voltage,
        airborne=airborne,
        tilt_deg=tilt,
        speed_mps=speed,
        attitude_error_deg=att_err,
        rates_radps=rates,
        sources=sources,
        warnings=warnings,
        lost_control=lost,
        command_top=table.vehicle.command_top,
    )


def _trim_runs(mask: np.ndarray, t_s: np.ndarray, margin_s: float) -> np.ndarray:
    """``mask`` with ``margin_s`` [s] cut from both ends of each run of True."""
    out = mask.copy()
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        keep = (t_s[a:b] >= t_s[a] + margin_s) & (t_s[a:b] <= t_s[b - 1] - margin_s)
        out[a:b] = keep
    return out


def geometry_of(table: FlightTable, motor_count: int) -> Geometry | None:
    """The frame geometry from the log's facts, or PX4's numbering for the motor count.

    Returns ``None`` for a frame whose numbering is not known (a coaxial X8 without a mixer
    in the log): the per-motor test then has no geometry to balance moments with.
    """
    v = table.vehicle
    if v.motor_position_m is not None and v.motor_spin is not None:
        xy = np.asarray(v.motor_position_m, float)[:, :2]
        arm = float(np.mean(np.hypot(xy[:, 0], xy[:, 1])))
        # The flight table's spin is +1 for a clockwise rotor, whose reaction torque yaws the
        # body counter-clockwise (-z in FRD).
        return Geometry(xy / arm, -np.asarray(v.motor_spin, float), "the log's parameters")
    frame = (v.frame or "").lower()
    if motor_count not in FRAME_OF_MOTORS or "x8" in frame or "coax" in frame:
        return None
    if table.kind.startswith("ardupilot") and motor_count != 4:
        # ArduCopter numbers its hexa and octo motors differently from PX4; its quad X is
        # PX4's.
        return None
    xy, spin = frame_geometry(FRAME_OF_MOTORS[motor_count], 1.0)
    return Geometry(xy, spin, f"assumed: PX4's {FRAME_OF_MOTORS[motor_count]} numbering")


def lagged_square(t_s: np.ndarray, u: np.ndarray, tau_s: float) -> np.ndarray:
    """``u^2`` through a first-order lag of ``tau_s`` [s]: the rotor speed's square [-].

    The log's median sample interval stands for every interval (logs are near-uniform).
    """
    if tau_s <= 0.0:
        return u**2
    dt = float(np.median(np.diff(t_s)))
    a = 1.0 - np.exp(-dt / tau_s)
    return lfilter([a], [1.0, a - 1.0], u, axis=0) ** 2


@dataclass(frozen=True)
class IdentifiedVehicle:
    """The nominal model of a vehicle identified from data (one of the two nominal kinds).

    Attributes
    ----------
    motor_count : int
    geometry : Geometry or None
        ``None`` when the log's motor numbering is not known.
    lag_s : float
        Rotor-speed time constant [s] that fits the vertical channel best.
    thrust_gain_mps2 : float
        Specific thrust per unit of ``sum(u_lag^2)`` [m/s^2] at the start of the flight.
    hover_command : float
        Mean motor command that hovers the vehicle [-].
    attitude_gain : numpy.ndarray
        Roll, pitch and yaw angular acceleration per unit of commanded moment in arm units of
        ``u_lag^2`` [rad/s^2] (NaN where the log has no rates).
    start_voltage_v : float or None
        Battery voltage at take-off [V] (``None`` without a voltage channel).
    source : str
        What it was identified from (this flight's training part, or a reference flight).
    command_interval_s : float
        Median interval [s] of the logged motor command.
    """

    motor_count: int
    geometry: Geometry | None
    lag_s: float
    thrust_gain_mps2: float
    hover_command: float
    attitude_gain: np.ndarray
    start_voltage_v: float | None
    source: str
    command_interval_s: float = 0.0

    kind = "identified from data"
    main_channels = ("thrust", "fx", "fy")

    def candidates(self, basis: Any) -> list[Any]:
        """Weak motor (one per motor), battery sag, ground effect, mass change, drag: as far
        as the flight's channels carry them
        (:func:`quadgs.analyzer.identified_effects.identified_candidates`)."""
        from quadgs.analyzer.identified_effects import identified_candidates

        return identified_candidates(basis)

    def variables(self, basis: Any) -> dict[str, np.ndarray]:
        """Height, time, energy drawn, speed, mean command and tilt per sample."""
        return basis.variables()

    def describe(self) -> str:
        """One paragraph for the report."""
        geo = self.geometry.source if self.geometry else "motor positions unknown"
        motors = (
            "the collective command for every motor"
            if self.motor_count == 1
            else f"{self.motor_count} motors ({geo})"
        )
        if np.isfinite(self.attitude_gain).all():
            gains = ", ".join(f"{g:.3g}" for g in self.attitude_gain)
            attitude = f"attitude response (roll, pitch, yaw) {gains} rad/s^2 per unit moment"
        elif self.motor_count == 1:
            attitude = "attitude response not identified (no per-motor command)"
        elif self.geometry is None:
            attitude = "attitude response not identified (the motor positions are unknown)"
        else:
            missing = ", ".join(
                axis
                for axis, g in zip(("roll", "pitch", "yaw"), self.attitude_gain, strict=True)
                if not np.isfinite(g)
            )
            attitude = (
                f"attitude response not identified in {missing} (no body rates, or rates that "
                "do not follow the commanded moments: too coarse, or a motor numbering that "
                "is not the log's)"
            )
        lag = f"rotor lag {1000 * self.lag_s:.0f} ms"
        if self.lag_s >= max(LAG_GRID_S):
            # The longest lag smooths most: on a coarse or noisy log it wins by smoothing
            # the noise, not by describing the rotors.
            lag = (
                f"rotor lag not resolved (the longest tried, {1000 * self.lag_s:.0f} ms, fits "
                f"best; the motor command is logged every {1000 * self.command_interval_s:.0f}"
                " ms)"
            )
        return (
            f"Nominal model identified from {self.source}: {motors}; {lag}; hover at a mean "
            f"command of {self.hover_command:.3f}; "
            f"specific thrust {self.thrust_gain_mps2:.4g} m/s^2 per unit of sum(u^2); "
            f"{attitude}; every motor assumed equal."
        )


def identify(samples: Samples, geometry: Geometry | None, source: str) -> IdentifiedVehicle:
    """Identify the healthy-vehicle model from the airborne samples given.

    Parameters
    ----------
    samples : Samples
        The flight (only ``samples.airborne`` rows are used).
    geometry : Geometry or None
    source : str
        Words for what the samples are (for the report).

    Returns
    -------
    IdentifiedVehicle

    Raises
    ------
    AnalysisError
        When fewer than 5 s of the flight are airborne.
    """
    air = samples.airborne
    dt = float(np.median(np.diff(samples.t_s)))
    if air.sum() * dt < 5.0:
        raise AnalysisError(
            f"only {air.sum() * dt:.1f} s of the flight can be analysed (the motors above rest, "
            "clear of the floor and of each take-off and touch-down): too little to identify "
            "the vehicle"
        )
    y = samples.thrust_mps2[air]
    best = None
    for tau in LAG_GRID_S:
        S = lagged_square(samples.t_s, samples.u, tau).sum(axis=1)[air]
        k = float(S @ y / (S @ S))
        sse = float(np.sum((y - k * S) ** 2))
        if best is None or sse < best[0]:
            best = (sse, tau, k)
    _, tau, k = best
    hover = float(np.sqrt(G_MPS2 / k / samples.u.shape[1]))
    gain = np.full(3, np.nan)
    if geometry is not None and samples.rates_radps is not None:
        gain = _attitude_gain(samples, geometry, tau)
    v0 = None
    if samples.voltage_v is not None:
        v0 = float(np.median(samples.voltage_v[air][: max(10, int(2.0 / dt))]))
    return IdentifiedVehicle(
        motor_count=samples.u.shape[1],
        geometry=geometry,
        lag_s=float(tau),
        thrust_gain_mps2=k,
        hover_command=hover,
        attitude_gain=gain,
        start_voltage_v=v0,
        source=source,
        command_interval_s=dt,
    )


def _attitude_gain(samples: Samples, geometry: Geometry, tau_s: float) -> np.ndarray | None:
    """Angular acceleration per commanded moment, one least-squares gain per axis (with an
    offset, which a centre-of-mass offset or a trim would make)."""
    F = lagged_square(samples.t_s, samples.u, tau_s)
    m = F @ geometry.moment_rows.T
    out = np.full(3, np.nan)
    air = samples.airborne
    for k in range(3):
        alpha = _smooth_derivative(samples.t_s, samples.rates_radps[:, k], 0.05)
        ok = air & np.isfinite(alpha)
        if ok.sum() < 50:
            continue
        X = np.column_stack([m[ok, k], np.ones(ok.sum())])
        gain = float(np.linalg.lstsq(X, alpha[ok], rcond=None)[0][0])
        # A commanded moment that turns the vehicle the other way is no response: the rates
        # are too coarse (an attitude's slope at 10 Hz) or the motor numbering is not the log's.
        out[k] = gain if gain > 0 else np.nan
    return out


def _lost_control(
    t_s: np.ndarray,
    u: np.ndarray,
    running: np.ndarray,
    attitude_error_deg: np.ndarray,
    tilt_deg: np.ndarray,
    command_top: float | None,
) -> tuple[float, float] | None:
    """When (time [s]) the attitude first stayed :data:`LOST_CONTROL_DEG` from its setpoint
    (or from level, without a setpoint) for :data:`LOST_CONTROL_S`, the motors ``running``
    and one of them flat out
    within 2 s before or during that spell, and the largest error [deg] from then on; None
    if it never did."""
    error = (
        np.nan_to_num(attitude_error_deg)
        if np.isfinite(attitude_error_deg).any()
        else np.where(tilt_deg > 2 * LOST_CONTROL_DEG, tilt_deg, 0.0)
    )
    at_top = flat_out(u, running, command_top)[0].any(axis=1)
    dt = float(np.median(np.diff(t_s)))
    off = running & (error > LOST_CONTROL_DEG)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], off.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if (b - a) * dt >= LOST_CONTROL_S and at_top[max(a - int(2.0 / dt), 0) : b].any():
            return float(t_s[a]), float(np.max(error[a:]))
    return None
