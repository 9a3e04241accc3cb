"""The closed-loop scenario of chapters 8 and 9: the 12-state LQR flying figure 8.5's steps.

The plant is the simulator's own quaternion rigid body (:func:`simulator.plant.derivative`,
free flight), driven through the linear motor map of eq 6.6 with the
PWM saturation of 7.1.3, by the continuous LQR of eq 8.5 acting on the ideal state
("ideal sensors", 9.1.3). The motors' first-order lag is optional (off by default: the LQR
of eq 8.5 is designed without it, and with it the closed loop rings at about 5 Hz, which
figure 8.5's "absence of overshoot and oscillations" rules out). The LQR sees the
position error in the yaw-rotated frame: the thesis does not say how its controller met
the 1 rad yaw of the scenario, and a body-velocity LQR on NED position errors circles
instead of stepping once psi = 1 rad (measured here), where figure 8.5 shows clean steps.

References (figure 8.5; the step times are read off its axes, the thesis does not print
them): start hovering at 1 m; at 0 s the height reference steps to 2 m, at 6 s psi to
1 rad, at 16 s X to 1 m, at 26 s Y to 1 m; unit steps throughout (8.1). The run lasts 50 s
(figures 8.3, 9.3, 9.4, 9.8).

The chapter-9 sensors sample this flight at 50 Hz with MODEL.md's motors-on noise, the
ADC resolution of the firmware's factors and the chapter's gyro bias ramp
``b_g(t) = (0.40, 0.40, 0.93) t`` (deg/s)/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from quadgs.simulator import design as dz
from quadgs.simulator.params import NOMINAL, VehicleParams
from quadgs.simulator.plant import (
    STATE_SIZE,
    X_POS,
    X_QUAT,
    X_RATE,
    X_ROTOR,
    X_VEL,
    derivative,
    euler_angles,
    nominal_model,
)

#: The chapter-9 gyro bias ramp [(deg/s)/s] per axis (MODEL.md, 9.1.3).
GYRO_BIAS_RAMP_DEGPS_PER_S = (0.40, 0.40, 0.93)


@dataclass(frozen=True)
class StepReference:
    """One unit step of figure 8.5: which state, when, from what to what."""

    name: str  # "X", "Y", "Z" (height, m, up) or "psi" (rad)
    time_s: float
    initial: float
    final: float


@dataclass(frozen=True)
class Scenario:
    """The flight of figure 8.5 / chapter 9 and how finely it is integrated.

    Attributes
    ----------
    duration_s : float
        Length of the run [s].
    dt_s : float
        RK4 step [s] (the fastest closed-loop pole is -182 rad/s: 2 ms keeps RK4 exact).
    sample_period_s : float
        Sensor and estimator period [s] (the firmware's 50 Hz).
    steps : tuple of StepReference
        The references.
    motor_lag : bool
        Include the motors' first-order lag (tau of MODEL.md).
    lqr_q : tuple of float
        Diagonal of the LQR state weight (eq 8.5's by default; R is eq 8.5's).
    """

    duration_s: float = 50.0
    dt_s: float = 0.002
    sample_period_s: float = NOMINAL.firmware.period_s
    steps: tuple[StepReference, ...] = (
        StepReference("Z", 0.0, 1.0, 2.0),
        StepReference("psi", 6.0, 0.0, 1.0),
        StepReference("X", 16.0, 0.0, 1.0),
        StepReference("Y", 26.0, 0.0, 1.0),
    )
    motor_lag: bool = False
    lqr_q: tuple[float, ...] = dz.Q_EQ_8_5

    @property
    def n_samples(self) -> int:
        """Number of sensor samples of the run (both ends included)."""
        return round(self.duration_s / self.sample_period_s) + 1


def _state_index(name: str) -> tuple[int, float]:
    """Index in the 12-state and the sign that maps a reference onto it (height is -z)."""
    return {"X": (6, 1.0), "Y": (7, 1.0), "Z": (8, -1.0), "psi": (11, 1.0)}[name]


def reference_state(scenario: Scenario, t_s: float) -> np.ndarray:
    """The 12-state reference at ``t_s`` [s] (zero but for x, y, z and psi)."""
    ref = np.zeros(12)
    for step in scenario.steps:
        index, sign = _state_index(step.name)
        ref[index] = sign * (step.final if t_s >= step.time_s else step.initial)
    return ref


@dataclass(frozen=True)
class Flight:
    """The sampled ideal flight (one row per sensor sample).

    Attributes
    ----------
    t_s : ndarray (n,)
        Sample times [s].
    state : ndarray (n, 12)
        The Euler-angle state (see :mod:`quadgs.simulator.design`).
    rate_dot_radps2 : ndarray (n, 3)
        Angular acceleration (the accelerometer's lever arm needs it) [rad/s^2].
    reference : ndarray (n, 12)
        The reference in force at each sample.
    pwm_us : ndarray (n, 4)
        The PWM commanded at each sample [us].
    omega_radps : ndarray (n, 4)
        Rotor speeds [rad/s].
    """

    t_s: np.ndarray
    state: np.ndarray
    rate_dot_radps2: np.ndarray
    reference: np.ndarray
    pwm_us: np.ndarray
    omega_radps: np.ndarray


@njit(cache=True)
def _stage(
    x: np.ndarray,
    ref: np.ndarray,
    gains: np.ndarray,
    motor: np.ndarray,
    lag: bool,
    model: np.ndarray,
    err: np.ndarray,
    pwm: np.ndarray,
    target: np.ndarray,
    dx: np.ndarray,
) -> None:
    """The LQR on the ideal state, the motor map of eq 6.6, then the plant's derivative.

    ``motor`` rows: PWM0, gain k, PWM_deq, and (lo, hi, 0, 0) saturation [us].
    """
    phi, theta, psi = euler_angles(x)
    c, s = math.cos(psi), math.sin(psi)
    ex = x[X_POS] - ref[0]
    ey = x[X_POS + 1] - ref[1]
    err[0] = x[X_VEL]
    err[1] = x[X_VEL + 1]
    err[2] = x[X_VEL + 2]
    err[3] = x[X_RATE]
    err[4] = x[X_RATE + 1]
    err[5] = x[X_RATE + 2]
    # Position error in the yaw-rotated frame: the hover model is the same at any heading.
    err[6] = c * ex + s * ey
    err[7] = -s * ex + c * ey
    err[8] = x[X_POS + 2] - ref[2]
    err[9] = phi
    err[10] = theta
    err[11] = math.atan2(math.sin(psi - ref[3]), math.cos(psi - ref[3]))
    for i in range(4):
        u = motor[0, i]
        for j in range(12):
            u -= gains[i, j] * err[j]
        u = min(max(u, motor[3, 0]), motor[3, 1])
        pwm[i] = u
        target[i] = max(motor[1, i] * (u - motor[2, i]), 0.0)
        if not lag:
            x[X_ROTOR + i] = target[i]
    derivative(x, 0.0, target, model, False, dx)


@njit(cache=True)
def _fly_samples(
    x: np.ndarray,
    refs: np.ndarray,
    gains: np.ndarray,
    motor: np.ndarray,
    lag: bool,
    model: np.ndarray,
    per_sample: int,
    dt: float,
    out_state: np.ndarray,
    out_rate_dot: np.ndarray,
    out_pwm: np.ndarray,
    out_omega: np.ndarray,
) -> None:
    """Record one sample per row of ``refs`` and integrate to the next (RK4, ``x`` in place)."""
    n = x.shape[0]
    err = np.zeros(12)
    pwm = np.zeros(4)
    target = np.zeros(4)
    k1, k2, k3, k4 = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    xt = np.zeros(n)
    for k in range(refs.shape[0]):
        ref = refs[k]
        _stage(x, ref, gains, motor, lag, model, err, pwm, target, k1)
        phi, theta, psi = euler_angles(x)
        for j in range(3):
            out_state[k, j] = x[X_VEL + j]
            out_state[k, 3 + j] = x[X_RATE + j]
            out_state[k, 6 + j] = x[X_POS + j]
            out_rate_dot[k, j] = k1[X_RATE + j]
        out_state[k, 9] = phi
        out_state[k, 10] = theta
        out_state[k, 11] = psi
        for i in range(4):
            out_pwm[k, i] = pwm[i]
            out_omega[k, i] = max(x[X_ROTOR + i], 0.0)
        for _ in range(per_sample):
            _stage(x, ref, gains, motor, lag, model, err, pwm, target, k1)
            for j in range(n):
                xt[j] = x[j] + 0.5 * dt * k1[j]
            _stage(xt, ref, gains, motor, lag, model, err, pwm, target, k2)
            for j in range(n):
                xt[j] = x[j] + 0.5 * dt * k2[j]
            _stage(xt, ref, gains, motor, lag, model, err, pwm, target, k3)
            for j in range(n):
                xt[j] = x[j] + dt * k3[j]
            _stage(xt, ref, gains, motor, lag, model, err, pwm, target, k4)
            for j in range(n):
                x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


def fly(
    scenario: Scenario = Scenario(),
    params: VehicleParams = NOMINAL,
    progress: Callable[[int], None] | None = None,
) -> Flight:
    """Integrate the 12-state LQR closed loop of eq 8.5 over ``scenario``.

    The body is the simulator's own plant kernel (:func:`simulator.plant.derivative`, free
    flight, no floor); with ``motor_lag`` off the rotors follow eq 6.6 instantly. The
    reference holds between samples, as a Simulink step does for a fixed-step solver.

    Parameters
    ----------
    scenario : Scenario
        References, duration and step.
    params : VehicleParams
        The vehicle.
    progress : callable, optional
        Called with the number of samples done since the last call (for a tqdm bar).

    Returns
    -------
    Flight
        The flight sampled every ``scenario.sample_period_s``.
    """
    hover = dz.trim(params)
    lin = dz.analytic_linearization(params, hover)
    gains = dz.lqr(lin.A, lin.B, np.diag(scenario.lqr_q), np.diag(dz.R_EQ_8_5))
    per_sample = max(1, round(scenario.sample_period_s / scenario.dt_s))
    dt = scenario.sample_period_s / per_sample
    n = scenario.n_samples
    t = np.arange(n) * scenario.sample_period_s
    reference = np.array([reference_state(scenario, tk) for tk in t])
    refs = reference[:, [6, 7, 8, 11]].copy()
    motor = np.zeros((4, 4))
    motor[0], motor[1], motor[2] = hover.pwm0_us, hover.gain_radps_per_us, hover.pwm_deq_us
    motor[3, 0:2] = params.motor.pwm_min_us, params.motor.pwm_max_us
    x = np.zeros(STATE_SIZE)
    x[X_POS + 2] = reference_state(scenario, -math.inf)[8]
    x[X_QUAT] = 1.0
    x[X_ROTOR : X_ROTOR + 4] = hover.omega0_radps
    model = nominal_model(params)
    state, rate_dot = np.zeros((n, 12)), np.zeros((n, 3))
    pwm, omega = np.zeros((n, 4)), np.zeros((n, 4))
    chunk = 250
    for start in range(0, n, chunk):
        stop = min(n, start + chunk)
        _fly_samples(
            x,
            refs[start:stop],
            gains,
            motor,
            scenario.motor_lag,
            model,
            per_sample,
            dt,
            state[start:stop],
            rate_dot[start:stop],
            pwm[start:stop],
            omega[start:stop],
        )
        if progress is not None:
            progress(stop - start)
    return Flight(t, state, rate_dot, reference, pwm, omega)


@dataclass(frozen=True)
class StepMetrics:
    """Rise time (to 90 % of the step) and settling time (within 2 % for good) [s]."""

    rise_s: float
    settling_s: float


def step_metrics(
    t_s: np.ndarray, y: np.ndarray, step: StepReference, end_s: float | None = None
) -> StepMetrics:
    """Rise and settling time of ``y`` after ``step`` (8.1's definitions).

    The rise time is the time from the step until ``y`` first covers 90 % of the step; the
    settling time the time from the step until ``y`` stays within 2 % of the step's size
    around the final value, up to ``end_s`` (the next step, or the end of the run).

    Parameters
    ----------
    t_s : ndarray
        Times [s].
    y : ndarray
        The response, in the step's units.
    step : StepReference
        The step.
    end_s : float, optional
        End of the window [s].

    Returns
    -------
    StepMetrics
        ``nan`` where the response never rises or never settles in the window.
    """
    end_s = t_s[-1] if end_s is None else end_s
    window = (t_s >= step.time_s) & (t_s <= end_s)
    t, yy = t_s[window] - step.time_s, y[window]
    size = step.final - step.initial
    progress = (yy - step.initial) / size
    risen = np.nonzero(progress >= 0.9)[0]
    rise = float(t[risen[0]]) if risen.size else math.nan
    outside = np.nonzero(np.abs(progress - 1.0) > 0.02)[0]
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == t.size - 1:
        settling = math.nan
    else:
        settling = float(t[outside[-1] + 1])
    return StepMetrics(rise, settling)


def table_8_2(flight: Flight, scenario: Scenario = Scenario()) -> dict[str, StepMetrics]:
    """Table 8.2 from a flight: rise and settling time of each step, in its own window."""
    results = {}
    times = sorted(s.time_s for s in scenario.steps)
    for step in scenario.steps:
        later = [t for t in times if t > step.time_s]
        end = later[0] if later else flight.t_s[-1]
        index, sign = _state_index(step.name)
        results[step.name] = step_metrics(flight.t_s, sign * flight.state[:, index], step, end)
    return results


@dataclass(frozen=True)
class SensorSamples:
    """The chapter-9 sensor readings of a flight, in the firmware's units and signs.

    Attributes
    ----------
    t_s : ndarray (n,)
    gyro_radps : ndarray (n, 3)
        p, q, r with noise and the bias ramp.
    accel_mps2 : ndarray (n, 3)
        Gravity in body axes minus the lever-arm terms (eq 4.13), firmware sign (+g on z).
    heading_rad : ndarray (n,)
        Compass heading in the craft's plane [rad] (psi for a level craft), whole degrees.
    pwm_us : ndarray (n, 4)
        The commanded PWM [us].
    """

    t_s: np.ndarray
    gyro_radps: np.ndarray
    accel_mps2: np.ndarray
    heading_rad: np.ndarray
    pwm_us: np.ndarray


def gyro_bias_radps(t_s: np.ndarray) -> np.ndarray:
    """The chapter-9 gyro bias ``b_g(t)`` [rad/s] at times ``t_s``, shape (n, 3)."""
    ramp = np.radians(np.asarray(GYRO_BIAS_RAMP_DEGPS_PER_S))
    return np.asarray(t_s)[:, None] * ramp[None, :]


def sense(
    flight: Flight, params: VehicleParams = NOMINAL, seed: int = 0, bias: bool = True
) -> SensorSamples:
    """Sample the chapter-9 sensors along ``flight`` (seeded, reproducible).

    Noise: white, variance = spectral power x sample rate (eq 4.19), motors-on figures of
    MODEL.md; gyros and accelerometers quantized to the firmware's ADC factors, the compass
    to whole degrees as the firmware keeps it.

    Parameters
    ----------
    flight : Flight
        The ideal flight.
    params : VehicleParams
        The vehicle (noise figures, ADC factors, IMU position).
    seed : int
        Seed of ``numpy.random.default_rng``.
    bias : bool
        Add the gyro bias ramp (``False`` for a noise-only control run).

    Returns
    -------
    SensorSamples
        One reading per flight sample.
    """
    rng = np.random.default_rng(seed)
    s = params.sensors
    n = flight.t_s.size
    rate_hz = 1.0 / np.median(np.diff(flight.t_s))
    gyro_sigma = np.radians(np.sqrt(np.asarray(s.gyro_psd_on_deg2ps2_per_hz) * rate_hz))
    accel_sigma = np.sqrt(np.asarray(s.accel_psd_on_m2ps4_per_hz) * rate_hz)
    compass_sigma = math.radians(math.sqrt(s.compass_psd_deg2_per_hz * rate_hz))
    rates = flight.state[:, 3:6]
    r_imu = np.asarray(s.imu_position_m)
    lever = np.cross(flight.rate_dot_radps2, r_imu) + np.cross(rates, np.cross(rates, r_imu))
    phi, theta, psi = flight.state[:, 9], flight.state[:, 10], flight.state[:, 11]
    g0 = params.body.gravity_mps2
    gravity = g0 * np.column_stack(
        [-np.sin(theta), np.cos(theta) * np.sin(phi), np.cos(theta) * np.cos(phi)]
    )
    accel = gravity - lever + accel_sigma * rng.standard_normal((n, 3))
    accel = np.clip(accel, -s.accel_saturation_mps2, s.accel_saturation_mps2)
    accel = np.round(accel / s.accel_count_mps2) * s.accel_count_mps2
    gyro = rates + gyro_sigma * rng.standard_normal((n, 3))
    if bias:
        gyro = gyro + gyro_bias_radps(flight.t_s)
    gyro = np.clip(gyro, -s.gyro_saturation_radps, s.gyro_saturation_radps)
    gyro = np.round(gyro / s.gyro_count_radps) * s.gyro_count_radps
    # North seen in the craft's plane: the 2-axis compass (MODEL.md).
    north_x = np.cos(theta) * np.cos(psi)
    north_y = np.sin(phi) * np.sin(theta) * np.cos(psi) - np.cos(phi) * np.sin(psi)
    heading = np.arctan2(-north_y, north_x) + compass_sigma * rng.standard_normal(n)
    heading = np.radians(np.round(np.degrees(heading)))
    return SensorSamples(flight.t_s.copy(), gyro, accel, heading, flight.pwm_us.copy())
