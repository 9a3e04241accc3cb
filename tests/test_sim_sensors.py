"""Sensors at the ADC level (MODEL.md "Sensors as the firmware reads them"; simulator.sensors)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadgs.effects import parse_effects
from quadgs.simulator import plant, sensors
from quadgs.simulator.effects import build_model
from quadgs.simulator.params import NOMINAL

S = NOMINAL.sensors
C_A = 3.3 / 1023 / 0.33 * 9.81
C_G = 3.3 / 1023 / 0.0033 * math.pi / 180
ZERO_NOISE = np.zeros(sensors.NOISE_SIZE)


def _state(phi=0.0, theta=0.0, psi=0.0, h=0.5, rates=(0.0, 0.0, 0.0), rotors=0.0):
    x = plant.rest_state()
    # scipy: intrinsic z-y-x (yaw first), scalar last -> the plant's scalar first.
    qx, qy, qz, qw = Rotation.from_euler("ZYX", [psi, theta, phi]).as_quat()
    x[plant.X_QUAT : plant.X_QUAT + 4] = (qw, qx, qy, qz)
    x[plant.X_POS + 2] = -h
    x[plant.X_RATE : plant.X_RATE + 3] = rates
    x[plant.X_ROTOR : plant.X_ROTOR + 4] = rotors
    return x


def _read(x, dx=None, model=None, noise=ZERO_NOISE, t_s=0.0):
    model = plant.nominal_model() if model is None else model
    dx = np.zeros(plant.STATE_SIZE) if dx is None else dx
    adc = np.zeros(sensors.ADC_SIZE, dtype=np.int64)
    mag = sensors.sense(x, dx, t_s, model, noise, adc)
    return adc, mag


def _range_count(d_m: float) -> int:
    d = min(d_m, 0.8)
    return min(1023, max(0, math.floor(14883.6 / (100 * d + 6.7) - 92.8 + 0.5)))


def test_counts_at_rest_are_the_rest_levels():
    adc, mag = _read(plant.rest_state())
    assert adc.tolist() == [512, 512, 614, 381, 381, 381, 1023]
    assert mag == 0
    # The firmware's conversion of that range count: 0.066 m (MODEL.md).
    firmware_height_m = (14883.6 / (1023 + 92.8) - 6.7) / 100
    assert firmware_height_m == pytest.approx(0.066, abs=5e-4)


def test_tilted_offset_imu_against_hand_computation():
    phi, theta = 0.2, -0.15
    rates = np.array([0.8, -0.5, 0.3])
    domega = np.array([4.0, -3.0, 2.0])
    x = _state(phi=phi, theta=theta, psi=0.4, rates=rates)
    dx = np.zeros(plant.STATE_SIZE)
    dx[plant.X_RATE : plant.X_RATE + 3] = domega
    adc, _ = _read(x, dx)
    r = np.array([0.0, 0.0, -0.052])  # the IMU 5.2 cm above the centre of mass
    gravity = 9.81 * np.array(
        [-math.sin(theta), math.cos(theta) * math.sin(phi), math.cos(theta) * math.cos(phi)]
    )
    a = gravity - (np.cross(domega, r) + np.cross(rates, np.cross(rates, r)))
    expected = [
        math.floor(512 + a[0] / C_A + 0.5),
        math.floor(512 - a[1] / C_A + 0.5),
        math.floor(614 + (a[2] - 9.81) / C_A + 0.5),
        math.floor(381 + rates[0] / C_G + 0.5),
        math.floor(381 + rates[1] / C_G + 0.5),
        math.floor(381 - rates[2] / C_G + 0.5),
    ]
    assert adc[:6].tolist() == expected
    # The lever arm matters here: without it x would read differently.
    assert math.floor(512 + gravity[0] / C_A + 0.5) != expected[0]


def test_com_offset_moves_the_imu_lever_arm():
    rates = np.array([0.0, 0.0, 3.0])  # yaw spin: centripetal at an off-axis IMU
    x = _state(rates=rates)
    adc_nominal, _ = _read(x)
    adc_offset, _ = _read(x, model=build_model(parse_effects(["com_offset:x=0.05,y=0"])))
    # IMU 5 cm behind the centre of mass: omega x (omega x r) = (+0.45, 0, 0) m/s^2,
    # subtracted: a_x = -0.45 m/s^2 -> about 4.7 counts below 512.
    assert adc_nominal[0] == 512
    assert adc_offset[0] == math.floor(512 - 0.05 * 9.0 / C_A + 0.5)


@pytest.mark.parametrize(
    ("h", "phi", "theta"), [(0.3, 0.0, 0.0), (0.4, 0.3, 0.0), (0.4, -0.2, 0.25), (0.2, 0.0, -0.4)]
)
def test_range_finder_tilt_geometry(h, phi, theta):
    adc, _ = _read(_state(phi=phi, theta=theta, h=h))
    assert adc[sensors.ADC_RANGE] == _range_count(h / (math.cos(phi) * math.cos(theta)))


def test_range_finder_clips_near_the_floor_and_holds_beyond_0_8_m():
    # 1023 counts is d = 6.6 cm; below that the formula exceeds the ADC's range.
    assert _read(_state(h=0.07))[0][sensors.ADC_RANGE] == _range_count(0.07) < 1023
    assert 14883.6 / (100 * 0.06 + 6.7) - 92.8 > 1023
    assert _read(_state(h=0.06))[0][sensors.ADC_RANGE] == 1023
    held = _read(_state(h=0.8))[0][sensors.ADC_RANGE]
    assert held == _range_count(0.8)
    for h in (0.81, 1.2, 5.0):
        assert _read(_state(h=h))[0][sensors.ADC_RANGE] == held
    assert _read(_state(h=0.79))[0][sensors.ADC_RANGE] != held
    # Tilted so far that body z misses the floor: the reading holds too.
    assert _read(_state(h=0.5, phi=1.6))[0][sensors.ADC_RANGE] == held


@pytest.mark.parametrize(("psi_deg", "tenths"), [(0, 0), (30, 3300), (-45, 450), (90, 2700)])
def test_compass_reads_minus_psi_in_tenths(psi_deg, tenths):
    assert _read(_state(psi=math.radians(psi_deg)))[1] == tenths


def _noise_std(rotor_radps: float) -> np.ndarray:
    x = _state(h=0.5, rotors=rotor_radps)
    noise = sensors.standard_noise(3, 4000)
    counts = np.array([_read(x, noise=n)[0] for n in noise], dtype=float)
    return counts.std(axis=0)


def test_noise_switches_between_motors_on_and_off_figures():
    on, off = _noise_std(400.0), _noise_std(40.0)  # threshold 50 rad/s
    gyro_on = np.sqrt(np.array(S.gyro_psd_on_deg2ps2_per_hz) * 50.0)  # deg/s rms
    accel_on = np.sqrt(np.array(S.accel_psd_on_m2ps4_per_hz) * 50.0)  # m/s^2 rms
    np.testing.assert_allclose(on[3:6], np.radians(gyro_on) / C_G, rtol=0.06)
    np.testing.assert_allclose(on[0:3], accel_on / C_A, rtol=0.06)
    # Motors off: below one count; the rounding leaves a small spread only.
    assert (off[:6] < 0.8).all()
    assert (on[:6] > 4 * off[:6]).all()
    assert on[6] == pytest.approx(10.0, rel=0.06)  # range finder, counts rms at 0.5 m


def test_compass_noise_is_2_5_deg_rms():
    x = _state(psi=math.radians(100))
    noise = sensors.standard_noise(4, 3000)
    tenths = np.array([_read(x, noise=n)[1] for n in noise], dtype=float)
    assert tenths.std() / 10 == pytest.approx(2.5, rel=0.06)


def test_sensors_saturate_before_the_adc():
    adc, _ = _read(_state(rates=(10.0, -10.0, 10.0)))  # 573 deg/s, beyond +-300
    sat = math.radians(300.0) / C_G
    assert adc[3:6].tolist() == [
        math.floor(381 + sat + 0.5),
        math.floor(381 - sat + 0.5),
        math.floor(381 - sat + 0.5),
    ]
    dx = np.zeros(plant.STATE_SIZE)
    dx[plant.X_RATE : plant.X_RATE + 3] = (0.0, 2000.0, 0.0)  # huge pitch acceleration
    adc, _ = _read(_state(), dx)
    # a_x = g0 sin... - (domega x r)_x = -(2000 * -0.052) = +104 m/s^2 -> clipped at +3 g
    assert adc[0] == math.floor(512 + 3 * 9.81 / C_A + 0.5)


def test_same_seed_same_noise():
    a, b, c = (sensors.standard_noise(s, 100) for s in (7, 7, 8))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_gyro_drift_and_scale_and_accel_bias_reach_the_counts():
    x = _state(rates=(0.5, 0.5, 0.5))
    base, _ = _read(x)
    drift, _ = _read(x, model=build_model(parse_effects(["gyro_bias_drift"])), t_s=10.0)
    # 0.40 deg/s/s x 10 s = 4 deg/s = 4.1 counts on x and y, 9.3 deg/s on z (sign: -r).
    assert (drift[3:5] - base[3:5]).tolist() == [4, 4]
    assert drift[5] - base[5] == -10 or drift[5] - base[5] == -9
    scaled, _ = _read(x, model=build_model(parse_effects(["gyro_scale:x=1.5,y=1,z=1"])))
    assert scaled[3] > base[3] and scaled[4] == base[4]
    biased, _ = _read(x, model=build_model(parse_effects(["accel_bias:x=0.5,y=0,z=0"])))
    assert biased[0] - base[0] == 5  # 0.5 m/s^2 = 5.2 counts
