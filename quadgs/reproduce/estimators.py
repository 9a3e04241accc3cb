"""The attitude estimators of chapter 9, one interface: a sensor sample in, an attitude out.

Every estimator is a class with ``update(sample) -> Attitude`` and ``reset()``; each keeps
its own state, so two instances never share anything. They read what the firmware reads
(and a recording holds): gyro rates [rad/s], the accelerometer in the firmware's sign
(``+g`` on z at rest, i.e. gravity in body axes), the compass heading in the craft's plane
[rad] and, for the linear Kalman filter, the PWM written to the motors.

Where the extracted thesis lost a formula's detail, the choice made is stated beside it:

- the compass is a 2-axis sensor: its measured north vector is ``(cos h, -sin h, 0)`` in
  body axes, ``h`` the heading; its output in eq 6.8 is ``N_y = -sin psi``;
- covariances (eq 9.11, lost): ``Q_d = Q T`` and ``R_d = R / T`` with R the spectral powers
  of eq 9.12 converted to SI (the gyro entries are in (deg/s)^2/Hz, the compass's in deg^2/Hz);
- the passive filters use ``k_a = 0.5`` (accelerometer), ``k_m = 0.6`` (compass) and
  ``k_P = 5`` (9.1.3's "0.5, 0.6 and 5"); the bias gain ``k_I`` is not printed: 1 is used
  (their steady errors under the bias ramp, ``c / (k_I k_a)``, then match table 9.1's means).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from quadgs.errors import QuadgsError
from quadgs.simulator import design as dz
from quadgs.simulator.params import NOMINAL, VehicleParams

#: Cut-off time constant of the first complementary filter [s] (9.1.1: 1/T = 1/0.8 rad/s).
FIRST_FILTER_TIME_CONSTANT_S = 0.8
#: Passive filter weights (9.1.3): accelerometer, compass, proportional gain.
PASSIVE_K_ACCEL = 0.5
PASSIVE_K_COMPASS = 0.6
PASSIVE_K_P = 5.0
#: Bias gain of eq 9.9 (not printed in the thesis; see the module docstring).
PASSIVE_K_I = 1.0
#: Eq 9.12: process noise of (P, Q, R, phi, theta, psi), measurement spectral powers of
#: (a_x, a_y, g_x, g_y, g_z, N_y), initial covariance.
LINEAR_KF_Q = (0.001, 0.001, 1.0, 0.001, 0.001, 10.0)
KF_R_PSD = (0.09325, 0.08853, 0.245, 0.3012, 0.1961, 0.295)
#: Eq 9.14 / 9.15: process noise of (phi, theta, psi) (the trust in the gyros).
ATTITUDE_KF_Q = (0.02, 0.02, 2.0)
#: Process noise of the bias states of eq 9.16 [(rad/s)^2/s] (not printed; chosen so the
#: bias estimate follows the chapter's ramp within a few seconds).
EKF_BIAS_Q = 1e-3


class EstimatorInputError(QuadgsError, ValueError):
    """A recording lacks what an estimator needs, or an estimator name is unknown."""


@dataclass(frozen=True)
class SensorSample:
    """One tick of sensor readings, as the firmware sees them.

    Attributes
    ----------
    t_s : float
        Time [s].
    gyro_radps : ndarray (3,)
        p, q, r [rad/s].
    accel_mps2 : ndarray (3,)
        Accelerometer, firmware sign (``(0, 0, +g)`` level and at rest) [m/s^2].
    heading_rad : float
        Compass heading in the craft's plane [rad]: psi for a level craft.
    pwm_us : ndarray (4,) or None
        Servo widths written this tick [us] (0 = stopped); only the linear Kalman filter
        of eq 9.12 reads it.
    """

    t_s: float
    gyro_radps: np.ndarray
    accel_mps2: np.ndarray
    heading_rad: float
    pwm_us: np.ndarray | None = None


@dataclass(frozen=True)
class Attitude:
    """Roll, pitch and yaw [rad]; yaw wrapped to (-pi, pi]."""

    phi_rad: float
    theta_rad: float
    psi_rad: float


def wrap_angle(angle_rad: float | np.ndarray) -> float | np.ndarray:
    """``angle`` wrapped to (-pi, pi] [rad]."""
    return np.arctan2(np.sin(angle_rad), np.cos(angle_rad))


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _rotation_step(w: np.ndarray, dt: float) -> np.ndarray:
    """``exp([w]x dt)`` by Rodrigues' formula: the rotation the body turns through."""
    angle = float(np.linalg.norm(w)) * dt
    if angle < 1e-12:
        return np.eye(3) + _skew(w) * dt
    K = _skew(w / np.linalg.norm(w))
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _euler_of(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] of a body -> NED rotation (yaw first)."""
    phi = math.atan2(R[2, 1], R[2, 2])
    theta = -math.asin(min(1.0, max(-1.0, R[2, 0])))
    psi = math.atan2(R[1, 0], R[0, 0])
    return phi, theta, psi


def _measured_vectors(sample: SensorSample) -> tuple[np.ndarray, np.ndarray]:
    """Unit gravity direction and 2-axis north in body axes from one sample."""
    accel = np.asarray(sample.accel_mps2, dtype=float)
    norm = float(np.linalg.norm(accel))
    down = accel / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])
    h = sample.heading_rad
    return down, np.array([math.cos(h), -math.sin(h), 0.0])


class Estimator(ABC):
    """One attitude estimator: ``update`` per sample, ``reset`` to start over.

    Parameters
    ----------
    params : VehicleParams
        The vehicle (gravity, the linear model, the control period).
    """

    #: Short name (``run_estimator``'s key).
    name: ClassVar[str]
    #: What the thesis calls it.
    label: ClassVar[str]

    def __init__(self, params: VehicleParams = NOMINAL) -> None:
        self.params = params
        self.period_s = params.firmware.period_s
        self.g0 = params.body.gravity_mps2
        self._t_prev: float | None = None
        self.reset()

    def reset(self) -> None:
        """Forget every sample seen."""
        self._t_prev = None
        self._reset()

    def _dt(self, t_s: float) -> tuple[float, bool]:
        """The step since the previous sample [s] (the nominal period first) and first-ness."""
        first = self._t_prev is None
        dt = self.period_s if first else t_s - self._t_prev
        if not dt > 0.0 or dt > 1.0:
            dt = self.period_s
        self._t_prev = t_s
        return dt, first

    def update(self, sample: SensorSample) -> Attitude:
        """Take one sample; return the attitude estimate after it."""
        dt, first = self._dt(sample.t_s)
        phi, theta, psi = self._update(sample, dt, first)
        return Attitude(float(phi), float(theta), float(wrap_angle(psi)))

    @abstractmethod
    def _reset(self) -> None: ...

    @abstractmethod
    def _update(
        self, sample: SensorSample, dt: float, first: bool
    ) -> tuple[float, float, float]: ...


def attitude_from_vectors(down: np.ndarray, north: np.ndarray) -> tuple[float, float, float]:
    """Algorithm 9.1: the DCM from the accelerometer and compass, then its Euler angles.

    Columns of ``S = R^T``: north, ``down x north``, down, each normalised (the 2-axis
    compass's north is not orthogonal to down when tilted; the thesis keeps it so).
    """
    S = np.column_stack([north, np.cross(down, north), down])
    S = S / np.linalg.norm(S, axis=0)
    return _euler_of(S.T)


class FirstComplementary(Estimator):
    """First complementary filter (9.1.1, algorithms 9.1 and 9.2, eq 9.3 and 9.4).

    The angles of algorithm 9.1 go through a first-order low-pass filter, the angles of the
    gyro-integrated DCM (algorithm 9.2, with its orthogonality split and renormalisation)
    through the complementary high-pass filter; the estimate is their sum. Nothing is
    unwrapped: when the integrated bias carries an angle past the range of atan2/asin the
    estimate jumps, the non-continuity 9.1.3 reports.
    """

    name = "first_complementary"
    label = "First Filter"

    def __init__(
        self,
        params: VehicleParams = NOMINAL,
        time_constant_s: float = FIRST_FILTER_TIME_CONSTANT_S,
    ) -> None:
        self.time_constant_s = time_constant_s
        super().__init__(params)

    def _reset(self) -> None:
        self._R = np.eye(3)
        self._low = np.zeros(3)
        self._high_state = np.zeros(3)

    def _update(self, sample: SensorSample, dt: float, first: bool) -> tuple[float, float, float]:
        down, north = _measured_vectors(sample)
        measured = np.array(attitude_from_vectors(down, north))
        if first:
            phi, theta, psi = measured
            self._R = dz.rotation_body_to_ned(phi, theta, psi)
        else:
            self._R = self._R @ (np.eye(3) + _skew(np.asarray(sample.gyro_radps)) * dt)
            S = self._R.T.copy()
            error = float(S[:, 0] @ S[:, 2])
            c1 = S[:, 0] - S[:, 2] * error / 2.0
            c3 = S[:, 2] - S[:, 0] * error / 2.0
            S = np.column_stack([c1, np.cross(c3, c1), c3])
            S = S / np.linalg.norm(S, axis=0)
            self._R = S.T
        gyro_angles = np.array(_euler_of(self._R))
        a = math.exp(-dt / self.time_constant_s)
        if first:
            self._low = measured.copy()
            self._high_state = gyro_angles.copy()
        else:
            self._low = a * self._low + (1.0 - a) * measured
            self._high_state = a * self._high_state + (1.0 - a) * gyro_angles
        estimate = self._low + (gyro_angles - self._high_state)
        return estimate[0], estimate[1], estimate[2]


class PassiveComplementary(Estimator):
    """Passive complementary filter on SO(3) (eq 9.8).

    ``dR/dt = R [Omega + k_P w]x`` with ``w = sum_i k_i v_i x v^_i``: the measured
    directions (gravity, the compass's north in the craft's plane) against the estimate's.
    """

    name = "passive_complementary"
    label = "Passive Filter"
    bias_gain: ClassVar[float] = 0.0

    def __init__(
        self,
        params: VehicleParams = NOMINAL,
        k_accel: float = PASSIVE_K_ACCEL,
        k_compass: float = PASSIVE_K_COMPASS,
        k_p: float = PASSIVE_K_P,
    ) -> None:
        self.k_accel, self.k_compass, self.k_p = k_accel, k_compass, k_p
        super().__init__(params)

    def _reset(self) -> None:
        self._R = np.eye(3)
        self._bias = np.zeros(3)

    def _correction(self, down: np.ndarray, north: np.ndarray) -> np.ndarray:
        R = self._R
        down_hat = R[2, :]  # R^T e_z
        north_hat = R[0, :].copy()  # R^T e_x, seen by a 2-axis sensor: in the craft's plane
        north_hat[2] = 0.0
        n = float(np.linalg.norm(north_hat))
        north_hat = north_hat / n if n > 1e-9 else north
        return self.k_accel * np.cross(down, down_hat) + self.k_compass * np.cross(north, north_hat)

    def _update(self, sample: SensorSample, dt: float, first: bool) -> tuple[float, float, float]:
        down, north = _measured_vectors(sample)
        if first:
            self._R = dz.rotation_body_to_ned(*attitude_from_vectors(down, north))
        else:
            w = self._correction(down, north)
            rate = np.asarray(sample.gyro_radps) - self._bias + self.k_p * w
            self._R = self._R @ _rotation_step(rate, dt)
            self._bias = self._bias - self.bias_gain * w * dt
        return _euler_of(self._R)


class PassiveBias(PassiveComplementary):
    """Passive complementary filter with bias compensation (eq 9.9): ``db/dt = -k_I w``."""

    name = "passive_bias"
    label = "Filter w Bias Compensation"
    bias_gain = PASSIVE_K_I


def _r_diag(params: VehicleParams, period_s: float, rows: tuple[int, ...]) -> np.ndarray:
    """R_d of eq 9.12's spectral powers in SI for the chosen outputs (see module doc)."""
    deg2 = (math.pi / 180.0) ** 2
    si = np.array(KF_R_PSD) * np.array([1.0, 1.0, deg2, deg2, deg2, deg2])
    return np.diag(si[list(rows)] / period_s)


class _Kalman(Estimator):
    """Shared measurement update of the Kalman filters."""

    def _correct(self, y: np.ndarray, y_hat: np.ndarray, H: np.ndarray, R: np.ndarray) -> None:
        S = H @ self._P @ H.T + R
        K = np.linalg.solve(S, H @ self._P).T
        self._x = self._x + K @ (y - y_hat)
        self._P = (np.eye(self._x.size) - K @ H) @ self._P


class LinearKalman(_Kalman):
    """Simple linear Kalman filter (eq 9.12) on ``X = (P, Q, R, phi, theta, psi)``.

    The model is the observable part of eq 6.8 driven by the PWM (its rate rows of B),
    discretized with eq 6.11; the outputs ``(a_x, a_y, g_x, g_y, g_z, N_y)``. Stopped or
    idling motors (PWM 0, or the v2 ground idle below every dead zone: on the floor) count
    as the trim: the linear model knows no floor.
    """

    name = "linear_kalman"
    label = "Linear Filter"
    _STATES = (3, 4, 5, 9, 10, 11)
    _OUTPUTS = (0, 1, 3, 4, 5, 7)

    def __init__(self, params: VehicleParams = NOMINAL) -> None:
        hover = dz.trim(params)
        lin = dz.analytic_linearization(params, hover)
        s, o = np.array(self._STATES), np.array(self._OUTPUTS)
        self._A, self._B = lin.A[np.ix_(s, s)], lin.B[s]
        self._C, self._D = lin.C_gravity[np.ix_(o, s)], lin.D_gravity[o]
        # ZOH models by step length [us]: a recording at a telemetry divider has longer steps.
        self._models: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._pwm0 = np.asarray(hover.pwm0_us)
        self._idle_us = params.firmware.ground_idle_us
        self._Q = np.diag(LINEAR_KF_Q) * params.firmware.period_s
        self._R = _r_diag(params, params.firmware.period_s, tuple(range(6)))
        super().__init__(params)

    def _reset(self) -> None:
        self._x = np.zeros(6)
        self._P = np.eye(6)
        self._u = np.zeros(4)

    def _update(self, sample: SensorSample, dt: float, first: bool) -> tuple[float, float, float]:
        if not first:
            key = round(dt * 1e6)
            if key not in self._models:
                self._models[key] = dz.zoh(self._A, self._B, dt)
            Ad, Bd = self._models[key]
            self._x = Ad @ self._x + Bd @ self._u
            self._P = Ad @ self._P @ Ad.T + self._Q * (dt / self.period_s)
        pwm = self._pwm0 if sample.pwm_us is None else np.asarray(sample.pwm_us, dtype=float)
        self._u = np.where(pwm > self._idle_us, pwm - self._pwm0, 0.0)
        y = np.concatenate(
            [
                np.asarray(sample.accel_mps2)[:2],
                np.asarray(sample.gyro_radps),
                [-math.sin(sample.heading_rad)],
            ]
        )
        self._correct(y, self._C @ self._x + self._D @ self._u, self._C, self._R)
        return self._x[3], self._x[4], self._x[5]


class ImprovedKalman(_Kalman):
    """Improved linear Kalman filter (eq 9.13, 9.14): the gyros are the input.

    ``X = (phi, theta, psi)``, ``dX/dt = U``; outputs ``(a_x, a_y, N_y) = (-g theta,
    g phi, -psi)``, linear, so the yaw estimate cannot pass 1 rad (9.2.4's 57 deg).
    """

    name = "improved_kalman"
    label = "Improved Filter"

    def __init__(self, params: VehicleParams = NOMINAL) -> None:
        T = params.firmware.period_s
        self._Q = np.diag(ATTITUDE_KF_Q) * T
        self._R = _r_diag(params, T, (0, 1, 5))
        super().__init__(params)

    def _n_states(self) -> int:
        return 3

    def _reset(self) -> None:
        self._x = np.zeros(self._n_states())
        self._P = np.zeros((self._n_states(), self._n_states()))

    def _predict(self, gyro: np.ndarray, dt: float) -> None:
        self._x = self._x + gyro * dt
        self._P = self._P + self._Q * (dt / self.period_s)

    def _output(self) -> tuple[np.ndarray, np.ndarray]:
        g = self.g0
        H = np.array([[0.0, -g, 0.0], [g, 0.0, 0.0], [0.0, 0.0, -1.0]])
        return H @ self._x, H

    def _update(self, sample: SensorSample, dt: float, first: bool) -> tuple[float, float, float]:
        if not first:
            self._predict(np.asarray(sample.gyro_radps, dtype=float), dt)
        y = np.array([sample.accel_mps2[0], sample.accel_mps2[1], -math.sin(sample.heading_rad)])
        y_hat, H = self._output()
        self._correct(y, y_hat, H, self._R)
        return self._x[0], self._x[1], self._x[2]


class ExtendedKalman(ImprovedKalman):
    """EKF of algorithm 9.3 / eq 9.15: the compass output ``-sin psi`` linearized at each step."""

    name = "ekf"
    label = "Extended Filter"

    def _output(self) -> tuple[np.ndarray, np.ndarray]:
        g = self.g0
        phi, theta, psi = self._x[:3]
        y_hat = np.array([-g * theta, g * phi, -math.sin(psi)])
        H = np.zeros((3, self._n_states()))
        H[0, 1], H[1, 0], H[2, 2] = -g, g, -math.cos(psi)
        return y_hat, H


class ExtendedKalmanBias(ExtendedKalman):
    """EKF with gyro-bias states (eq 9.16): ``X = (phi, theta, psi, b_p, b_q, b_r)``.

    ``d(angles)/dt = U - b``, ``db/dt = 0`` (a random walk of intensity ``EKF_BIAS_Q``).
    """

    name = "ekf_bias"
    label = "EKF with Bias States"

    def __init__(self, params: VehicleParams = NOMINAL) -> None:
        super().__init__(params)
        T = params.firmware.period_s
        self._Q = np.diag((*ATTITUDE_KF_Q, EKF_BIAS_Q, EKF_BIAS_Q, EKF_BIAS_Q)) * T

    def _n_states(self) -> int:
        return 6

    def _predict(self, gyro: np.ndarray, dt: float) -> None:
        F = np.eye(6)
        F[0:3, 3:6] = -dt * np.eye(3)
        self._x[0:3] = self._x[0:3] + (gyro - self._x[3:6]) * dt
        self._P = F @ self._P @ F.T + self._Q * (dt / self.period_s)


#: Every estimator, by name, in the thesis's order.
ESTIMATORS: dict[str, type[Estimator]] = {
    cls.name: cls
    for cls in (
        FirstComplementary,
        PassiveComplementary,
        PassiveBias,
        LinearKalman,
        ImprovedKalman,
        ExtendedKalman,
        ExtendedKalmanBias,
    )
}


def make_estimator(name: str, params: VehicleParams = NOMINAL) -> Estimator:
    """A new estimator by its name (see :data:`ESTIMATORS`)."""
    try:
        cls = ESTIMATORS[name]
    except KeyError:
        known = ", ".join(ESTIMATORS)
        raise EstimatorInputError(f"unknown estimator {name!r} (known: {known})") from None
    return cls(params)


def run_on_arrays(
    estimator: Estimator,
    t_s: np.ndarray,
    gyro_radps: np.ndarray,
    accel_mps2: np.ndarray,
    heading_rad: np.ndarray,
    pwm_us: np.ndarray | None = None,
) -> np.ndarray:
    """Feed ``estimator`` a whole series; return its attitudes, shape (n, 3) [rad].

    Parameters
    ----------
    estimator : Estimator
        Reset first, then fed every row.
    t_s : ndarray (n,)
        Times [s].
    gyro_radps, accel_mps2 : ndarray (n, 3)
        Rates [rad/s], accelerometer (firmware sign) [m/s^2].
    heading_rad : ndarray (n,)
        Compass heading in the craft's plane [rad].
    pwm_us : ndarray (n, 4), optional
        Servo widths [us].

    Returns
    -------
    ndarray (n, 3)
        phi, theta, psi [rad] after each sample.
    """
    estimator.reset()
    out = np.empty((len(t_s), 3))
    for k in range(len(t_s)):
        sample = SensorSample(
            float(t_s[k]),
            gyro_radps[k],
            accel_mps2[k],
            float(heading_rad[k]),
            None if pwm_us is None else pwm_us[k],
        )
        a = estimator.update(sample)
        out[k] = (a.phi_rad, a.theta_rad, a.psi_rad)
    return out


#: Recording columns the estimators read (RECORDING.md's full profile).
RECORDING_COLUMNS = ("t_ms", "p", "q", "r", "ax", "ay", "az", "heading")
PWM_COLUMNS = ("pwm1", "pwm2", "pwm3", "pwm4")


def run_estimator(
    name: str, recording: object, params: VehicleParams = NOMINAL
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the estimator ``name`` over a full-profile recording, for the replay's overlay.

    The recording's ``heading`` is the compass reading in whole degrees, ``(-psi) mod 360``
    (MODEL.md), so the heading fed in is ``-heading``; its ``az`` lacks the 0.125 m/s^2
    the firmware's 101-count offset leaves out, which is added back.

    Parameters
    ----------
    name : str
        A key of :data:`ESTIMATORS`.
    recording : protocol.recording.Recording
        From ``read_recording`` (anything with ``.data``, a dict of column -> array, and
        ``.path``).
    params : VehicleParams
        The vehicle.

    Returns
    -------
    (ndarray, ndarray, ndarray)
        phi, theta, psi [rad], one per recording row.

    Raises
    ------
    EstimatorInputError
        Unknown name, or a column missing (a basic-profile recording).
    """
    estimator = make_estimator(name, params)
    data = recording.data  # type: ignore[attr-defined]
    where = getattr(recording, "path", "recording")
    missing = [c for c in RECORDING_COLUMNS if c not in data]
    if missing:
        raise EstimatorInputError(
            f"{where}: estimator {name!r} needs the full profile; missing columns "
            + ", ".join(missing)
        )
    s = params.sensors
    az_missing = params.body.gravity_mps2 - s.accel_z_firmware_offset_count * s.accel_count_mps2
    t_s = np.asarray(data["t_ms"], dtype=float) / 1000.0
    gyro = np.column_stack([np.asarray(data[c], dtype=float) for c in ("p", "q", "r")])
    accel = np.column_stack([np.asarray(data[c], dtype=float) for c in ("ax", "ay", "az")])
    accel[:, 2] += az_missing
    heading = -np.radians(np.asarray(data["heading"], dtype=float))
    pwm = None
    if all(c in data for c in PWM_COLUMNS):
        pwm = np.column_stack([np.asarray(data[c], dtype=float) for c in PWM_COLUMNS])
    out = run_on_arrays(estimator, t_s, gyro, accel, heading, pwm)
    return out[:, 0], out[:, 1], out[:, 2]
