"""The nominal model as equation error: the recorded PWM replayed through the actuator chain.

The recorded servo widths drive the stable part of the model (saturation, dead zone, static
curve, first-order lag; MODEL.md 5.2, 5.3) on a 1 ms grid, and the rigid-body equations turn
the rotor speeds into a predicted vertical acceleration and angular accelerations. Those are
integrated (once for the gyro, twice for the height) and compared with the sensors in level
form with a free start value per short segment: nothing is fed back, so nothing diverges, and
white sensor noise stays white (a differenced gyro would make it a non-invertible MA(1)).

Every regressor at sample k uses inputs up to the tick before k only: the PWM written at
tick k acts from t_k on, and the range, gyro and compass samples at k are compared with
integrals up to t_k. The accelerometer and compass channels use the EKF's prior attitude
(the estimate before it saw the sample), so sensor noise never leaks into its own
regressor through the estimator.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, filtfilt, lfilter

from analyzer.flight import RANGE_HOLD_FROM_M, Flight
from simulator.params import NOMINAL, VehicleParams

GRID_S = 0.001  # the replay grid [s]: the simulator's own plant step and latency resolution
#: Longest segment [s] with one free start value (gyro) or start value and rate (height).
SEGMENT_S = {"z": 2.0, "p": 2.0, "q": 2.0, "r": 2.0, "heading": 4.0}
#: Shortest segment [s] kept.
MIN_SEGMENT_S = 0.3


@dataclass
class Channel:
    """One measured channel in level form.

    ``y`` is the measurement minus the nominal prediction at the channel's samples; ``seg``
    numbers the segments that each get free nuisance terms (polynomial of degree ``order`` in
    time; -1 for none); ``w`` are relative weights (inverse noise scale).
    """

    name: str
    unit: str
    rows: np.ndarray
    t_s: np.ndarray
    y: np.ndarray
    w: np.ndarray
    seg: np.ndarray
    order: int
    #: Smallest noise scale [unit] to assume (the quantisation step over sqrt 12).
    sigma_floor: float = 0.0

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.rows)


@dataclass
class Replay:
    """Rotor speeds and thrusts on the replay grid.

    Attributes
    ----------
    omega_radps : numpy.ndarray
        ``(G, 4)`` rotor speed at each grid instant [rad/s].
    thrust_N : numpy.ndarray
        ``(G, 4)`` mean thrust over each grid step [N].
    """

    omega_radps: np.ndarray
    thrust_N: np.ndarray


class Basis:
    """The flight on the replay grid: inputs, the nominal replay and the measured channels.

    Parameters
    ----------
    flight : Flight
        The checked recording.
    params : VehicleParams
        The nominal vehicle.
    """

    def __init__(self, flight: Flight, params: VehicleParams = NOMINAL) -> None:
        self.flight = flight
        self.params = params
        t_ms = flight.t_ms
        self.t0_ms = int(t_ms[0])
        self.n_grid = int(t_ms[-1] - t_ms[0]) + 1
        self.tick = (t_ms - t_ms[0]).astype(np.int64)
        grid_ms = self.t0_ms + np.arange(self.n_grid)
        self.grid_t_s = grid_ms / 1000.0
        self.row_of_grid = np.searchsorted(t_ms, grid_ms, side="right") - 1
        col = flight.col
        # The EKF's prior attitude at each row (what it predicted before seeing the row's
        # accelerometer), and the attitude held over each grid step.
        T = params.firmware.period_s
        self.phi_prior = np.concatenate([[col["phi"][0]], col["phi"][:-1] + T * col["p"][1:]])
        self.theta_prior = np.concatenate([[col["theta"][0]], col["theta"][:-1] + T * col["q"][1:]])
        self.psi_prior = np.concatenate([[col["psi"][0]], col["psi"][:-1] + T * col["r"][1:]])
        rog = self.row_of_grid
        self.cos_tilt_grid = np.cos(col["phi"][rog]) * np.cos(col["theta"][rog])
        self.rates_grid = np.stack([col["p"][rog], col["q"][rog], col["r"][rog]], axis=1)
        self._targets: np.ndarray | None = None
        self.nominal = self.replay()
        self.cache: dict[tuple, object] = {}
        psi_rate = (col["q"] * np.sin(col["phi"]) + col["r"] * np.cos(col["phi"])) / np.cos(
            col["theta"]
        )
        #: Yaw [deg] integrated from the gyros (Euler rate), per row.
        self.psi_gyro_deg = np.degrees(self.integrate_once(psi_rate[self.row_of_grid]))
        self.channels = self._channels()
        #: The nominal prediction's level-form columns (height and gyro channels).
        self.nominal_columns = self.dynamic_columns(self.nominal_accelerations())

    def smoothed_attitude(self) -> tuple[np.ndarray, np.ndarray]:
        """Roll and pitch [rad] per row from the gyros and accelerometers alone, two-sided.

        The integrated gyro is exact over short spans and drifts slowly; the accelerometer's
        tilt (eq 4.13) is unbiased but noisy: a zero-phase low-pass of their difference
        (crossover near 4 s, where the two errors are about equal) added back to the gyro
        integral is about three times more accurate than the firmware's estimate, whose
        0.4 s correction time lets the accelerometer noise through. It never reads the
        compass, so its errors are independent of the compass's noise.
        """
        if "attitude" not in self.cache:
            col = self.flight.col
            g = self.params.body.gravity_mps2
            T = self.params.firmware.period_s
            tilt_acc = (
                np.arcsin(np.clip(col["ay"] / g, -0.5, 0.5)),
                np.arcsin(np.clip(-col["ax"] / g, -0.5, 0.5)),
            )
            b, a = butter(2, 0.05 / (0.5 / T))
            out = []
            for rate, acc in zip((col["p"], col["q"]), tilt_acc, strict=True):
                gyro = np.cumsum(rate) * T
                out.append(gyro + filtfilt(b, a, acc - gyro))
            self.cache["attitude"] = (out[0], out[1])
        return self.cache["attitude"]  # type: ignore[return-value]

    # ----------------------------------------------------------------- the actuator chain
    def replay(
        self,
        delay_ms: int = 0,
        tau_s: tuple[float, float, float, float] | None = None,
        scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
    ) -> Replay:
        """The recorded PWM through the actuator chain.

        Parameters
        ----------
        delay_ms : int
            Transport delay [ms] between the written width and the motor.
        tau_s : tuple of 4 float, optional
            Motor time constants [s]; the nominal one for all if not given.
        scale : tuple of 4 float
            Multipliers on each static curve.

        Returns
        -------
        Replay
        """
        motor = self.params.motor
        if tau_s is None:
            tau_s = (motor.time_constant_s,) * 4
        if self._targets is None:
            row = self.row_of_grid
            pwm = np.where(row[:, None] >= 0, self.flight.pwm_us[np.maximum(row, 0)], 0.0)
            self._targets = np.stack(
                [
                    np.where(pwm[:, i] > 0, motor.omega_ss_radps(pwm[:, i], i), 0.0)
                    for i in range(4)
                ],
                axis=1,
            )
        delay = int(delay_ms)
        targets = self._targets
        if delay > 0:
            # A delay on the 1 ms grid is a shift; before the first write the motors are off.
            targets = np.concatenate([np.zeros((delay, 4)), targets[:-delay]])
        omega = np.empty((self.n_grid + 1, 4))
        for i in range(4):
            target = targets[:, i] * scale[i]
            a = float(np.exp(-GRID_S / tau_s[i]))
            out, _ = lfilter([0.0, 1.0 - a], [1.0, -a], target, zi=[target[0]])
            omega[:-1, i] = out
            omega[-1, i] = a * out[-1] + (1.0 - a) * target[-1]
        k_t = self.params.rotor.thrust_coeff_N_per_radps2
        thrust = 0.5 * k_t * (omega[:-1] ** 2 + omega[1:] ** 2)
        return Replay(omega[:-1], thrust)

    def accelerations(self, thrust_N: np.ndarray) -> dict[str, np.ndarray]:
        """Vertical and angular accelerations on the grid from rotor thrusts.

        Parameters
        ----------
        thrust_N : numpy.ndarray
            ``(G, 4)`` thrusts [N].

        Returns
        -------
        dict
            ``"z"``: height acceleration up [m/s^2] without gravity; ``"p"``, ``"q"``,
            ``"r"``: body angular accelerations from the thrust moments [rad/s^2].
        """
        body, rotor = self.params.body, self.params.rotor
        ix, iy, iz = body.inertia_kgm2
        f1, f2, f3, f4 = thrust_N.T
        d = body.arm_m
        return {
            "z": thrust_N.sum(axis=1) * self.cos_tilt_grid / body.mass_kg,
            "p": (f2 - f4) * d / ix,
            "q": (f1 - f3) * d / iy,
            "r": rotor.yaw_arm_m * (f1 - f2 + f3 - f4) / iz,
        }

    def nominal_accelerations(self, replay: Replay | None = None) -> dict[str, np.ndarray]:
        """Nominal accelerations including gravity and the gyroscopic coupling terms."""
        acc = self.accelerations((replay or self.nominal).thrust_N)
        ix, iy, iz = self.params.body.inertia_kgm2
        p, q, r = self.rates_grid.T
        acc["z"] = acc["z"] - self.params.body.gravity_mps2
        acc["p"] = acc["p"] + (iy - iz) * q * r / ix
        acc["q"] = acc["q"] + (iz - ix) * p * r / iy
        acc["r"] = acc["r"] + (ix - iy) * p * q / iz
        return acc

    # ------------------------------------------------------------------- integration
    def integrate_once(self, f_grid: np.ndarray) -> np.ndarray:
        """Integral from the grid's start to each row's time, at every row [unit s]."""
        c = np.concatenate([[0.0], np.cumsum(f_grid) * GRID_S])
        return c[self.tick]

    def integrate_twice(self, f_grid: np.ndarray) -> np.ndarray:
        """Double integral from the grid's start to each row's time, at every row [unit s^2]."""
        v = np.concatenate([[0.0], np.cumsum(f_grid) * GRID_S])
        pos = np.concatenate([[0.0], np.cumsum(0.5 * (v[:-1] + v[1:])) * GRID_S])
        return pos[self.tick]

    def dynamic_columns(self, acc: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Grid accelerations -> level-form columns of the height and gyro channels."""
        out: dict[str, np.ndarray] = {}
        for name, f in acc.items():
            if name not in self.channels:
                continue
            rows = self.channels[name].rows
            if name == "z":
                out[name] = self.integrate_twice(f)[rows]
            else:
                out[name] = self.integrate_once(f)[rows]
        return out

    def at_rows(self, name: str, values: np.ndarray) -> np.ndarray:
        """Per-row values picked at a channel's samples."""
        return values[self.channels[name].rows]

    # ---------------------------------------------------------------------- channels
    def _segments(self, rows: np.ndarray, max_s: float) -> np.ndarray:
        """Segment ids for contiguous airborne stretches, cut into pieces of at most max_s."""
        t = self.flight.t_s[rows]
        seg = np.full(len(rows), -1, dtype=np.int64)
        gap = np.concatenate([[True], np.diff(t) > 0.05])
        next_id = 0
        starts = [*np.flatnonzero(gap).tolist(), len(rows)]
        for a, b in itertools.pairwise(starts):
            span = t[b - 1] - t[a]
            pieces = max(1, int(np.ceil(span / max_s - 1e-9)))
            edges = t[a] + span * np.arange(pieces + 1) / pieces
            piece = np.clip(np.searchsorted(edges, t[a:b], side="right") - 1, 0, pieces - 1)
            for k in range(pieces):
                members = np.flatnonzero(piece == k) + a
                if len(members) and t[members[-1]] - t[members[0]] >= MIN_SEGMENT_S:
                    seg[members] = next_id
                    next_id += 1
        return seg

    def _channels(self) -> dict[str, Channel]:
        flight, params = self.flight, self.params
        col = flight.col
        g = params.body.gravity_mps2
        sens = params.sensors
        acc = self.nominal_accelerations()
        channels: dict[str, Channel] = {}
        air = flight.airborne

        # Height: range reads d along body z; h = d cos(phi) cos(theta).
        z = col["z"]
        ok = air & flight.range_update & (z < RANGE_HOLD_FROM_M)
        rows = np.flatnonzero(ok)
        cos_tilt = np.cos(col["phi"]) * np.cos(col["theta"])
        h_meas = z * cos_tilt
        denom = 100.0 * z + sens.range_offset_cm
        sigma = sens.range_noise_rms_count * denom**2 / (100.0 * sens.range_numerator)
        h_pred = self.integrate_twice(acc["z"])
        channels["z"] = self._make("z", "m", rows, (h_meas - h_pred)[rows], 1.0 / sigma[rows], 1)

        # Gyro rates: after offsets, in body axes; a sample with any gyro at its +-300 deg/s
        # stop is left out (the level form compares the reading itself).
        rate_max = np.max(np.abs(np.stack([col["p"], col["q"], col["r"]])), axis=0)
        acc_max = np.max(np.abs(np.stack([col["ax"], col["ay"], col["az"]])), axis=0)
        unsaturated = (rate_max < 0.98 * sens.gyro_saturation_radps) & (
            acc_max < 0.98 * sens.accel_saturation_mps2
        )
        rows = np.flatnonzero(air & unsaturated)
        for name in ("p", "q", "r"):
            pred = self.integrate_once(acc[name])
            channels[name] = self._make(
                name, "rad/s", rows, (col[name] - pred)[rows], np.ones(len(rows)), 0
            )

        # Accelerometer (eq 4.13): gravity in body axes minus the IMU lever-arm terms.
        rx, ry, rz = sens.imu_position_m
        del rx, ry
        p, q, r = col["p"], col["q"], col["r"]
        pdot = np.concatenate([[0.0], np.diff(self.integrate_once(acc["p"]))]) / 0.02
        qdot = np.concatenate([[0.0], np.diff(self.integrate_once(acc["q"]))]) / 0.02
        lever_x = qdot * rz + p * r * rz
        lever_y = -pdot * rz + q * r * rz
        lever_z = -rz * (p**2 + q**2)
        z_offset = g - sens.accel_z_firmware_offset_count * sens.accel_count_mps2
        php, thp = self.phi_prior, self.theta_prior
        self.accel_nominal = {
            "ax": -g * np.sin(thp) - lever_x,
            "ay": g * np.cos(thp) * np.sin(php) - lever_y,
            "az": g * np.cos(thp) * np.cos(php) - z_offset - lever_z,
        }
        for name in ("ax", "ay", "az"):
            res = col[name] - self.accel_nominal[name]
            channels[name] = self._make(name, "m/s^2", rows, res[rows], np.ones(len(rows)), -1)

        # Compass: the heading against the gyro's integrated yaw (Euler rate), free offset
        # and drift per segment (the gyro's calibration residual).
        psi_gyro = self.psi_gyro_deg
        heading = np.degrees(np.unwrap(np.radians(col["heading"])))
        y = np.degrees(np.unwrap(np.radians(heading + psi_gyro)))
        channels["heading"] = self._make("heading", "deg", rows, y[rows], np.ones(len(rows)), 1)

        # At rest on the floor (motors stopped): sensors against their calibrated rest values.
        rest = np.flatnonzero(flight.at_rest)
        if len(rest) >= 50:
            rest_value = {
                "ax": 0.0,
                "ay": 0.0,
                "az": sens.accel_z_firmware_offset_count * sens.accel_count_mps2,
            }
            for name in ("p", "q", "r"):
                # Roll and pitch keep their level: the boot calibration zeroed them, so a
                # level after landing is bias gathered in flight. Yaw gets a free offset:
                # a landed vehicle often still turns on the floor.
                order = 0 if name == "r" else -1
                channels[f"rest_{name}"] = Channel(
                    f"rest_{name}",
                    "rad/s",
                    rest,
                    flight.t_s[rest],
                    col[name][rest],
                    np.ones(len(rest)),
                    np.full(len(rest), 0 if order == 0 else -1, dtype=np.int64),
                    order,
                    sens.gyro_count_radps / np.sqrt(12.0),
                )
            for name in ("ax", "ay", "az"):
                channels[f"rest_{name}"] = Channel(
                    f"rest_{name}",
                    "m/s^2",
                    rest,
                    flight.t_s[rest],
                    col[name][rest] - rest_value[name],
                    np.ones(len(rest)),
                    np.full(len(rest), -1, dtype=np.int64),
                    -1,
                    sens.accel_count_mps2 / np.sqrt(12.0),
                )
        return channels

    def _make(
        self, name: str, unit: str, rows: np.ndarray, y: np.ndarray, w: np.ndarray, order: int
    ) -> Channel:
        if order < 0:
            seg = np.full(len(rows), -1, dtype=np.int64)
            keep = np.ones(len(rows), bool)
        else:
            seg = self._segments(rows, SEGMENT_S[name])
            keep = seg >= 0
        return Channel(
            name, unit, rows[keep], self.flight.t_s[rows[keep]], y[keep], w[keep], seg[keep], order
        )
