"""Effects of MODEL.md's last table: parsing, errors, and each one's documented direction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadgs.effects import EFFECT_IDS, make_effect, parse_effect, parse_effects
from quadgs.errors import QuadgsError
from quadgs.simulator import plant, sensors
from quadgs.simulator.effects import Effect, EffectError, build_model
from quadgs.simulator.params import NOMINAL
from tests.test_sim_sensors import _state

OMEGA0 = NOMINAL.hover_omega_radps
# MODEL.md's last table, in its order.
MODEL_MD_IDS = (
    "ground_effect",
    "battery_sag",
    "motor_gain",
    "motor_lag",
    "drag",
    "accel_specific_force",
    "mass",
    "inertia",
    "com_offset",
    "gyro_bias_drift",
    "gyro_scale",
    "mag_inclination",
    "compass_soft_iron",
    "latency",
    "yaw_torque",
    "blade_flapping",
    "accel_bias",
    "compass_bias",
    "rangefinder_bias",
)


def _deriv(model, x, target=None, t_s=0.0, ground=False):
    dx = np.zeros(plant.STATE_SIZE)
    target = np.zeros(4) if target is None else np.asarray(target, dtype=float)
    plant.derivative(x, t_s, target, model, ground, dx)
    return dx


def _hover(h=2.0, **kw):
    x = _state(h=h, **kw)
    x[plant.X_ROTOR : plant.X_ROTOR + 4] = OMEGA0
    return x


def _read(model, x, dx=None, t_s=0.0):
    adc = np.zeros(sensors.ADC_SIZE, dtype=np.int64)
    dx = np.zeros(plant.STATE_SIZE) if dx is None else dx
    mag = sensors.sense(x, dx, t_s, model, np.zeros(sensors.NOISE_SIZE), adc)
    return adc, mag


def _model(specs: list[str]) -> np.ndarray:
    return build_model(parse_effects(specs))


NOMINAL_MODEL = build_model()


def test_effect_ids_are_model_md_s_table():
    assert EFFECT_IDS == MODEL_MD_IDS


def test_no_effects_is_the_nominal_model():
    np.testing.assert_array_equal(build_model([]), plant.nominal_model(NOMINAL))


@pytest.mark.parametrize("effect_id", MODEL_MD_IDS)
def test_every_id_parses_with_defaults_and_round_trips(effect_id):
    effect = parse_effect(effect_id)
    assert effect.id == effect_id
    assert parse_effect(effect.spec()) == effect
    # Every effect with its defaults changes the model (nothing is a silent no-op).
    assert not np.array_equal(build_model([effect]), NOMINAL_MODEL)


def test_parameters_are_typed_and_named():
    e = parse_effect("motor_gain:motor=3,scale=0.9")
    assert e.parameters == {"motor": 3.0, "scale": 0.9}
    assert parse_effect(" ground_effect : k = 2.0 ") == make_effect("ground_effect", k=2.0)
    assert parse_effect("motor_lag:motor=all,tau=0.2").parameters == {"tau": 0.2, "motor": 0.0}
    assert isinstance(e, Effect)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("wind", "unknown effect 'wind' in 'wind'; known: ground_effect, battery_sag"),
        ("ground_effect:x=1", "its parameters: k"),
        ("ground_effect:k=abc", "k='abc' is not a number"),
        ("ground_effect:k", "expected name=value"),
        ("ground_effect:k=1,k=2", "parameter 'k' given twice"),
        ("motor_gain:motor=5", "motor=5 is outside [1, 4]"),
        ("motor_gain:motor=1.5", "must be a whole number"),
        ("latency:s=2", "outside [0, 1.2]"),
        ("accel_specific_force:x=1", "its parameters: none"),
        ("ground_effect:k=nan", "is not finite"),
    ],
)
def test_bad_specs_give_one_clear_error(spec, message):
    with pytest.raises(EffectError) as info:
        parse_effect(spec)
    assert message in str(info.value)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, QuadgsError) and isinstance(info.value, ValueError)


def test_unknown_id_message_lists_all_known_ids():
    with pytest.raises(EffectError) as info:
        parse_effect("nope")
    for effect_id in MODEL_MD_IDS:
        assert effect_id in str(info.value)


# --- each effect moves the plant or the sensors in its documented direction ---------------


def test_ground_effect_adds_thrust_near_the_floor_only():
    model = _model(["ground_effect:k=1.0"])
    low, high = _hover(h=0.15), _hover(h=5.0)
    up_low = -_deriv(model, low)[plant.X_VEL + 2]
    up_nominal = -_deriv(NOMINAL_MODEL, low)[plant.X_VEL + 2]
    assert up_nominal == pytest.approx(0.0, abs=1e-9)
    ratio = 1 / (1 - (0.127 / (4 * 0.15)) ** 2)  # Cheeseman-Bennett at z_r = 0.15 m
    assert up_low == pytest.approx(9.81 * (ratio - 1), rel=1e-6)
    assert -_deriv(model, high)[plant.X_VEL + 2] == pytest.approx(9.81 * 4e-5, abs=1e-3)


def test_battery_sag_scales_the_rotor_target_down_with_time_and_charge():
    x = _hover()
    target = np.full(4, 400.0)
    tau = 0.162
    nominal = _deriv(NOMINAL_MODEL, x, target, t_s=100.0)[plant.X_ROTOR]
    sag = _deriv(_model(["battery_sag:rate_per_s=0.001"]), x, target, t_s=100.0)
    assert sag[plant.X_ROTOR] == pytest.approx(nominal - 0.1 * 400.0 / tau)
    x[plant.X_CHARGE] = 50.0
    charge = _deriv(_model(["battery_sag:rate_per_s=0,per_charge=0.002"]), x, target)
    assert charge[plant.X_ROTOR] == pytest.approx(nominal - 0.1 * 400.0 / tau)
    assert sag[plant.X_CHARGE] == pytest.approx(1.0)  # 1 hover-second per second at omega0


def test_motor_gain_scales_one_motor():
    out_n, out_e = np.zeros(4), np.zeros(4)
    pwm = np.full(4, 1400, dtype=np.int64)
    plant.rotor_target(pwm, NOMINAL_MODEL, out_n)
    plant.rotor_target(pwm, _model(["motor_gain:motor=3,scale=0.9"]), out_e)
    np.testing.assert_allclose(out_e, out_n * np.array([1, 1, 0.9, 1]))


def test_motor_lag_slows_the_chosen_motors():
    x = _hover()
    target = np.full(4, OMEGA0 + 100.0)
    one = _deriv(_model(["motor_lag:tau=0.3,motor=2"]), x, target)
    every = _deriv(_model(["motor_lag:tau=0.3"]), x, target)
    rotors = slice(plant.X_ROTOR, plant.X_ROTOR + 4)
    np.testing.assert_allclose(one[rotors], [100 / 0.162, 100 / 0.3, 100 / 0.162, 100 / 0.162])
    np.testing.assert_allclose(every[rotors], np.full(4, 100 / 0.3))


def test_drag_opposes_horizontal_velocity_and_the_accelerometer_feels_it():
    x = _hover()
    x[plant.X_VEL : plant.X_VEL + 3] = (2.0, -1.0, 0.0)
    model = _model(["drag:c=0.3"])
    d_nom, d_drag = _deriv(NOMINAL_MODEL, x), _deriv(model, x)
    assert d_drag[plant.X_VEL] - d_nom[plant.X_VEL] == pytest.approx(-0.6 / 0.976)
    assert d_drag[plant.X_VEL + 1] - d_nom[plant.X_VEL + 1] == pytest.approx(0.3 / 0.976)
    # Specific force: a level craft decelerated by drag reads +0.61 m/s^2 on x (6 counts).
    adc, _ = _read(model, x, d_drag)
    assert adc[0] == math.floor(512 + 0.6 / 0.976 / (3.3 / 1023 / 0.33 * 9.81) + 0.5)
    assert _read(NOMINAL_MODEL, x, d_nom)[0][0] == 512


def test_specific_force_accelerometer_reads_zero_in_free_fall():
    x = _state(h=5.0)  # rotors stopped, no floor: free fall
    model = _model(["accel_specific_force"])
    adc_sf, _ = _read(model, x, _deriv(model, x))
    adc_nom, _ = _read(NOMINAL_MODEL, x, _deriv(NOMINAL_MODEL, x))
    assert adc_nom[2] == 614
    assert adc_sf[2] == 512  # zero g on z


def test_mass_and_inertia_change_the_accelerations():
    x = _hover()
    assert _deriv(_model(["mass:delta_kg=0.05"]), x)[plant.X_VEL + 2] == pytest.approx(
        9.81 * (1 - 0.976 / 1.026)
    )
    assert _deriv(_model(["mass:kg=0.926"]), x)[plant.X_VEL + 2] < 0  # lighter: climbs
    x[plant.X_ROTOR + 1] += 20.0  # roll moment
    nominal = _deriv(NOMINAL_MODEL, x)[plant.X_RATE]
    assert _deriv(_model(["inertia:scale=1.25"]), x)[plant.X_RATE] == pytest.approx(nominal / 1.25)
    assert _deriv(_model(["inertia:ix=0.0162"]), x)[plant.X_RATE] == pytest.approx(nominal / 2)


def test_com_offset_forward_pitches_the_nose_down_at_equal_thrust():
    x = _hover()
    dq = _deriv(_model(["com_offset:x=0.01"]), x)[plant.X_RATE + 1]
    thrust = 1.46e-5 * OMEGA0**2
    # All four rotors sit 1 cm behind the centre of mass: My = -4 T 0.01 m.
    assert dq == pytest.approx(-4 * thrust * 0.01 / 0.0081)
    dp = _deriv(_model(["com_offset:x=0,y=0.01"]), x)[plant.X_RATE]
    assert dp > 0  # centre of mass to the right: rolls right


def test_yaw_torque_and_blade_flapping_moments():
    x = _hover()
    x[plant.X_ROTOR] += 30.0  # M1 faster: yaw +
    nominal = _deriv(NOMINAL_MODEL, x)[plant.X_RATE + 2]
    stronger = _deriv(_model(["yaw_torque:k=0.039"]), x)[plant.X_RATE + 2]
    assert stronger == pytest.approx(nominal * 0.039 / (3.8e-7 / 1.46e-5))
    y = _hover()
    y[plant.X_VEL] = 1.0  # forward flight: the discs tilt back, nose-up moment
    dq = _deriv(_model(["blade_flapping:k_f=1e-5"]), y)[plant.X_RATE + 1]
    assert dq == pytest.approx(4 * 1e-5 * OMEGA0 * 1.0 / 0.0081)
    assert _deriv(NOMINAL_MODEL, y)[plant.X_RATE + 1] == 0.0


def test_latency_is_carried_in_the_model():
    assert _model(["latency:s=0.03"])[plant.M_LATENCY] == pytest.approx(0.03)


def test_gyro_effects_reach_the_counts():
    x = _state(rates=(0.3, 0.3, 0.3))
    base, _ = _read(NOMINAL_MODEL, x)
    drift, _ = _read(_model(["gyro_bias_drift"]), x, t_s=20.0)
    assert (drift[3:5] > base[3:5]).all() and drift[5] < base[5]  # z reads -r
    scaled, _ = _read(_model(["gyro_scale:x=2,y=1,z=1"]), x)
    assert scaled[3] - 381 == pytest.approx(2 * (base[3] - 381), abs=1)
    assert scaled[4] == base[4]


def test_accel_bias_adds_to_each_axis():
    x = _state()
    adc, _ = _read(_model(["accel_bias:x=0.3,y=0.3,z=0.3"]), x)
    c_a = 3.3 / 1023 / 0.33 * 9.81
    step = math.floor(0.3 / c_a + 0.5)
    assert adc[:3].tolist() == [512 + step, 512 - step, 614 + step]


def test_compass_effects_shift_the_heading():
    x = _state(psi=math.radians(90))
    _, base = _read(NOMINAL_MODEL, x)
    assert base == 2700
    assert _read(_model(["compass_bias:deg=5"]), x)[1] == 2650  # reads -psi
    # Soft iron a sin psi at psi = 90 deg: +3 deg of heading, 30 tenths less reading.
    assert _read(_model(["compass_soft_iron:a=3,b=0,c=0,d=0"]), x)[1] == 2670
    assert _read(_model(["compass_soft_iron:a=0,b=3,c=0,d=0"]), x)[1] == 2700
    # Inclination: level, no error; rolled 20 deg while heading north-east, the dip leaks in.
    assert _read(_model(["mag_inclination:deg=60"]), x)[1] == base
    tilted = _state(psi=math.radians(45), phi=math.radians(20))
    _, nominal_tilted = _read(NOMINAL_MODEL, tilted)
    _, dipped = _read(_model(["mag_inclination:deg=60"]), tilted)
    assert abs(dipped - nominal_tilted) > 100  # over 10 degrees of error


def test_rangefinder_bias_scales_and_offsets_the_distance():
    x = _state(h=0.4)
    adc, _ = _read(_model(["rangefinder_bias:s=1.1,b=0.02"]), x)
    d = 1.1 * 0.4 + 0.02
    assert adc[sensors.ADC_RANGE] == math.floor(14883.6 / (100 * d + 6.7) - 92.8 + 0.5)


def test_accel_bias_appears_after_the_offset_calibration():
    # MODEL.md: a bias "after calibration"; were it in the boot's readings too, the offsets
    # would absorb it and no flight could ever show it.
    from quadgs.simulator.batch import simulate

    nominal = simulate([], 3.0, seed=4)
    biased = simulate([], 3.0, seed=4, effects=parse_effects(["accel_bias:x=0.3,y=0,z=0"]))
    ax = biased.telemetry["ax"]
    assert np.nanmean(ax) - np.nanmean(nominal.telemetry["ax"]) == pytest.approx(0.3, abs=0.1)
