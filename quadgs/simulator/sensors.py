"""Sensors at the ADC level: the counts and compass words the firmware reads (MODEL.md).

One kernel, :func:`sense`, turns the plant's state (and its derivative, for the
accelerometer's lever-arm and specific-force terms) into

- ``adc``: ``int64[7]`` = accelerometer x, y, z, gyro x, y, z, range finder, as
  ``analogRead`` returns them (10 bits, clipped to 0..1023);
- the compass reading in tenths of degree, 0..3599 (the HMC6352 counts counter-clockwise
  as mounted: it reads ``(-psi) mod 360``).

Noise is white, drawn outside the compiled code from ``numpy.random.default_rng(seed)``
(:func:`standard_noise`) and scaled here by MODEL.md's motors-on or motors-off figures, so a
seed reproduces a flight exactly. The sensor effects (gyro bias drift and scale, accelerometer
bias and specific force, compass inclination, soft and hard iron, range finder scale and
offset) are read from the model vector built by :mod:`quadgs.simulator.effects`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quadgs.simulator.plant import (
    M_ACCEL_BIAS,
    M_ACCEL_REST,
    M_ACCEL_SAT,
    M_ACCEL_SIGMA_OFF,
    M_ACCEL_SIGMA_ON,
    M_ADC_MAX,
    M_C_A,
    M_C_G,
    M_COMPASS_BIAS,
    M_COMPASS_SIGMA,
    M_GRAVITY,
    M_GYRO_DRIFT,
    M_GYRO_REST,
    M_GYRO_SAT,
    M_GYRO_SCALE,
    M_GYRO_SIGMA_OFF,
    M_GYRO_SIGMA_ON,
    M_IMU_POS,
    M_MAG_INCL,
    M_MOTORS_ON,
    M_RANGE_BIAS,
    M_RANGE_COUNT_OFF,
    M_RANGE_MAX,
    M_RANGE_NUM,
    M_RANGE_OFF_CM,
    M_RANGE_SCALE,
    M_RANGE_SIGMA,
    M_SOFT_IRON,
    M_SPECIFIC_FORCE,
    STATE_SIZE,
    X_POS,
    X_QUAT,
    X_RATE,
    X_ROTOR,
    X_VEL,
    derivative,
)

#: ``adc`` indices.
ADC_AX, ADC_AY, ADC_AZ, ADC_GX, ADC_GY, ADC_GZ, ADC_RANGE = range(7)
ADC_SIZE = 7
#: Columns of one tick's standard-normal noise: gyro x, y, z, accel x, y, z, compass, range.
NOISE_SIZE = 8
#: Compass readings per turn: tenths of degree.
COMPASS_TENTHS = 3600


def standard_noise(seed: int, n_samples: int) -> np.ndarray:
    """Seeded standard-normal draws for ``n_samples`` sensor samples.

    Parameters
    ----------
    seed : int
        Seed of ``numpy.random.default_rng``.
    n_samples : int
        Number of samples (ticks).

    Returns
    -------
    numpy.ndarray
        ``float64[n_samples, NOISE_SIZE]``.
    """
    return np.random.default_rng(seed).standard_normal((n_samples, NOISE_SIZE))


@njit(cache=True)
def _count(value: float, adc_max: float) -> int:
    # The ADC rounds to the nearest step and cannot leave 0..adc_max.
    c = math.floor(value + 0.5)
    return int(min(max(c, 0.0), adc_max))


@njit(cache=True)
def _clip(value: float, limit: float) -> float:
    return min(max(value, -limit), limit)


@njit(cache=True)
def motors_running(x: np.ndarray, model: np.ndarray) -> bool:
    """Whether any rotor turns faster than the motors-on threshold (selects the noise)."""
    running = False
    for i in range(4):
        running = running or x[X_ROTOR + i] > model[M_MOTORS_ON]
    return running


@njit(cache=True)
def range_count(distance_m: float, model: np.ndarray, noise: float) -> int:
    """Range finder count for a distance [m] along body z (A.4's conversion inverted).

    Beyond ``range_max`` (0.8 m) the reading holds at its ``range_max`` value; close to the
    floor the count clips at the ADC's top.
    """
    d = min(distance_m, model[M_RANGE_MAX])
    value = model[M_RANGE_NUM] / (100.0 * d + model[M_RANGE_OFF_CM]) - model[M_RANGE_COUNT_OFF]
    return _count(value + noise * model[M_RANGE_SIGMA], model[M_ADC_MAX])


@njit(cache=True)
def sense(
    x: np.ndarray,
    dx: np.ndarray,
    t_s: float,
    model: np.ndarray,
    noise: np.ndarray,
    adc: np.ndarray,
) -> int:
    """Sensor readings of state ``x`` at time ``t_s``.

    Parameters
    ----------
    x : numpy.ndarray
        Plant state (:mod:`quadgs.simulator.plant`).
    dx : numpy.ndarray
        Its time derivative (the body's angular and linear acceleration).
    t_s : float
        Time since power-on [s] (gyro bias drift ramps with it).
    model : numpy.ndarray
        Model vector.
    noise : numpy.ndarray
        ``float64[NOISE_SIZE]`` standard-normal draws for this sample.
    adc : numpy.ndarray
        Output, ``int64[ADC_SIZE]`` counts.

    Returns
    -------
    int
        Compass reading [tenths of degree], 0..3599.
    """
    qw, qx, qy, qz = x[X_QUAT], x[X_QUAT + 1], x[X_QUAT + 2], x[X_QUAT + 3]
    s = 1.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    r00 = 1.0 - 2.0 * s * (qy * qy + qz * qz)
    r01 = 2.0 * s * (qx * qy - qw * qz)
    r20 = 2.0 * s * (qx * qz - qw * qy)
    r21 = 2.0 * s * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * s * (qx * qx + qy * qy)
    p, q, r = x[X_RATE], x[X_RATE + 1], x[X_RATE + 2]
    on = motors_running(x, model)
    adc_max = model[M_ADC_MAX]
    g = model[M_GRAVITY]

    # Accelerometer, eq 4.13: gravity in body axes minus the IMU point's lever-arm
    # acceleration domega/dt x r + omega x (omega x r).
    rx, ry, rz = model[M_IMU_POS], model[M_IMU_POS + 1], model[M_IMU_POS + 2]
    dp, dq, dr = dx[X_RATE], dx[X_RATE + 1], dx[X_RATE + 2]
    wrx = q * rz - r * ry
    wry = r * rx - p * rz
    wrz = p * ry - q * rx
    lx = dq * rz - dr * ry + (q * wrz - r * wry)
    ly = dr * rx - dp * rz + (r * wrx - p * wrz)
    lz = dp * ry - dq * rx + (p * wry - q * wrx)
    ax = g * r20 - lx
    ay = g * r21 - ly
    az = g * r22 - lz
    if model[M_SPECIFIC_FORCE] != 0.0:
        # eq 4.11: minus the centre of mass's inertial acceleration, dv/dt + omega x v.
        u, v, w = x[X_VEL], x[X_VEL + 1], x[X_VEL + 2]
        ax -= dx[X_VEL] + (q * w - r * v)
        ay -= dx[X_VEL + 1] + (r * u - p * w)
        az -= dx[X_VEL + 2] + (p * v - q * u)
    sig = M_ACCEL_SIGMA_ON if on else M_ACCEL_SIGMA_OFF
    ax += model[M_ACCEL_BIAS] + model[sig] * noise[3]
    ay += model[M_ACCEL_BIAS + 1] + model[sig + 1] * noise[4]
    az += model[M_ACCEL_BIAS + 2] + model[sig + 2] * noise[5]
    sat = model[M_ACCEL_SAT]
    c_a = model[M_C_A]
    adc[ADC_AX] = _count(model[M_ACCEL_REST] + _clip(ax, sat) / c_a, adc_max)
    adc[ADC_AY] = _count(model[M_ACCEL_REST + 1] - _clip(ay, sat) / c_a, adc_max)
    adc[ADC_AZ] = _count(model[M_ACCEL_REST + 2] + (_clip(az, sat) - g) / c_a, adc_max)

    # Gyros: scale, drift since power-on, noise; saturation before the ADC.
    sig = M_GYRO_SIGMA_ON if on else M_GYRO_SIGMA_OFF
    gp = model[M_GYRO_SCALE] * p + model[M_GYRO_DRIFT] * t_s + model[sig] * noise[0]
    gq = model[M_GYRO_SCALE + 1] * q + model[M_GYRO_DRIFT + 1] * t_s + model[sig + 1] * noise[1]
    gr = model[M_GYRO_SCALE + 2] * r + model[M_GYRO_DRIFT + 2] * t_s + model[sig + 2] * noise[2]
    sat = model[M_GYRO_SAT]
    c_g = model[M_C_G]
    rest = model[M_GYRO_REST]
    adc[ADC_GX] = _count(rest + _clip(gp, sat) / c_g, adc_max)
    adc[ADC_GY] = _count(rest + _clip(gq, sat) / c_g, adc_max)
    adc[ADC_GZ] = _count(rest - _clip(gr, sat) / c_g, adc_max)

    # Range finder along body z, from the centre of mass to the floor.
    h = -x[X_POS + 2]
    if r22 > 1e-6 and h > 0.0:
        distance = h / r22
    elif h > 0.0:
        distance = math.inf
    else:
        distance = 0.0
    distance = model[M_RANGE_SCALE] * distance + model[M_RANGE_BIAS]
    adc[ADC_RANGE] = range_count(distance, model, noise[7])

    # Compass: the field (north, dipping by the inclination) in body axes, its heading in
    # the craft's x-y plane.
    incl = model[M_MAG_INCL]
    mn, md = math.cos(incl), math.sin(incl)
    bx = r00 * mn + r20 * md
    by = r01 * mn + r21 * md
    heading = math.atan2(-by, bx)
    si = M_SOFT_IRON
    heading += (
        model[si] * math.sin(heading)
        + model[si + 1] * math.cos(heading)
        + model[si + 2] * math.sin(2.0 * heading)
        + model[si + 3] * math.cos(2.0 * heading)
        + model[M_COMPASS_BIAS]
        + model[M_COMPASS_SIGMA] * noise[6]
    )
    tenths = math.floor(-math.degrees(heading) * 10.0 + 0.5)
    return int(tenths % COMPASS_TENTHS)


@njit(cache=True)
def sample(
    x: np.ndarray,
    t_s: float,
    target_radps: np.ndarray,
    model: np.ndarray,
    ground: bool,
    noise: np.ndarray,
    adc: np.ndarray,
    dx: np.ndarray,
) -> int:
    """:func:`sense` with the state's derivative computed here (``dx`` is scratch)."""
    derivative(x, t_s, target_radps, model, ground, dx)
    return sense(x, dx, t_s, model, noise, adc)


@njit(cache=True)
def sample_at_rest(
    x: np.ndarray,
    t0_s: float,
    dt_s: float,
    model: np.ndarray,
    noise: np.ndarray,
    adc_out: np.ndarray,
    mag_out: np.ndarray,
) -> None:
    """Readings of a vehicle standing still at ``x``, motors off, one per row of ``noise``.

    For the firmware's boot calibration: sample ``k`` is taken at ``t0_s + k dt_s``.
    ``adc_out`` is ``int64[n, ADC_SIZE]``, ``mag_out`` ``int64[n]``.
    """
    dx = np.zeros(STATE_SIZE)
    target = np.zeros(4)
    for k in range(noise.shape[0]):
        mag_out[k] = sample(x, t0_s + k * dt_s, target, model, True, noise[k], adc_out[k], dx)
