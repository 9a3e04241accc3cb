"""The chapter-8/9 closed loop (compiled) against a plain reference, and its sensor model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadgs.reproduce import scenario as sc
from quadgs.simulator import design as dz
from quadgs.simulator.params import NOMINAL

SHORT = sc.Scenario(
    duration_s=3.0,
    steps=(
        sc.StepReference("Z", 0.0, 1.0, 1.5),
        sc.StepReference("psi", 0.5, 0.0, 0.6),
        sc.StepReference("X", 1.0, 0.0, 0.5),
        sc.StepReference("Y", 1.5, 0.0, -0.5),
    ),
)


def reference_flight(scenario: sc.Scenario) -> np.ndarray:
    """The same loop in plain numpy on the design module's Euler model (the reference)."""
    hover = dz.trim(NOMINAL)
    lin = dz.analytic_linearization(NOMINAL, hover)
    K = dz.lqr(lin.A, lin.B, np.diag(scenario.lqr_q), np.diag(dz.R_EQ_8_5))
    pwm0 = np.asarray(hover.pwm0_us)

    def deriv(x: np.ndarray, ref: np.ndarray) -> np.ndarray:
        err = x - ref
        c, s = math.cos(x[11]), math.sin(x[11])
        ex, ey = err[6], err[7]
        err[6], err[7] = c * ex + s * ey, -s * ex + c * ey
        err[11] = math.atan2(math.sin(err[11]), math.cos(err[11]))
        pwm = np.clip(pwm0 - K @ err, 1000, 2000)
        omega = np.maximum(hover.omega_linear_radps(pwm), 0.0)
        return dz.euler_state_derivative(x, omega, NOMINAL)

    per = round(scenario.sample_period_s / scenario.dt_s)
    dt = scenario.sample_period_s / per
    x = dz.hover_state(1.0)
    out = []
    for k in range(scenario.n_samples):
        ref = sc.reference_state(scenario, k * scenario.sample_period_s)
        out.append(x.copy())
        for _ in range(per):
            k1 = deriv(x, ref)
            k2 = deriv(x + 0.5 * dt * k1, ref)
            k3 = deriv(x + 0.5 * dt * k2, ref)
            k4 = deriv(x + dt * k3, ref)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(out)


def test_compiled_closed_loop_matches_the_plain_reference() -> None:
    flight = sc.fly(SHORT)
    ref = reference_flight(SHORT)
    assert flight.state.shape == ref.shape == (SHORT.n_samples, 12)
    np.testing.assert_allclose(flight.state, ref, atol=1e-7)
    # and it did move: every step shows
    assert flight.state[-1, 8] == pytest.approx(-1.5, abs=0.1)
    assert flight.state[-1, 11] > 0.4


def test_motor_lag_changes_the_flight_but_stays_stable() -> None:
    lagged = sc.fly(sc.Scenario(duration_s=SHORT.duration_s, steps=SHORT.steps, motor_lag=True))
    ideal = sc.fly(SHORT)
    assert np.abs(lagged.state - ideal.state).max() > 1e-3
    assert np.all(np.isfinite(lagged.state)) and np.abs(lagged.state[:, 9:11]).max() < 0.5
    # the rotors lag their command: at the Z step they start from omega0
    assert lagged.omega_radps[0] == pytest.approx(np.full(4, NOMINAL.hover_omega_radps))


def test_sensor_noise_bias_and_compass_follow_the_model() -> None:
    hover = sc.Scenario(duration_s=40.0, steps=())
    flight = sc.fly(hover)
    s = NOMINAL.sensors
    plain = sc.sense(flight, NOMINAL, seed=3, bias=False)
    biased = sc.sense(flight, NOMINAL, seed=3, bias=True)
    rate_hz = 1.0 / NOMINAL.firmware.period_s
    sigma = np.radians(np.sqrt(np.asarray(s.gyro_psd_on_deg2ps2_per_hz) * rate_hz))
    np.testing.assert_allclose(plain.gyro_radps.std(axis=0), sigma, rtol=0.1)
    accel_sigma = np.sqrt(np.asarray(s.accel_psd_on_m2ps4_per_hz) * rate_hz)
    np.testing.assert_allclose(plain.accel_mps2.std(axis=0), accel_sigma, rtol=0.1)
    assert plain.accel_mps2[:, 2].mean() == pytest.approx(NOMINAL.body.gravity_mps2, abs=0.15)
    # the bias ramp b_g(t) = (0.40, 0.40, 0.93) t deg/s per s, same noise underneath
    drift = np.degrees((biased.gyro_radps - plain.gyro_radps)[-50:].mean(axis=0))
    np.testing.assert_allclose(drift, np.array(sc.GYRO_BIAS_RAMP_DEGPS_PER_S) * 39.5, rtol=0.02)
    # the compass: whole degrees, 2.5 deg rms around a level heading of 0
    assert np.allclose(np.degrees(plain.heading_rad), np.round(np.degrees(plain.heading_rad)))
    assert np.degrees(plain.heading_rad).std() == pytest.approx(2.5, rel=0.15)
