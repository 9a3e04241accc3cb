"""The plant: rigid body, feet on the floor, motors (MODEL.md; simulator.plant)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadgs.simulator import plant
from quadgs.simulator.params import NOMINAL
from tests.sim_support import PlantRig, hover_controller

OMEGA0 = NOMINAL.hover_omega_radps


def _energy(x: np.ndarray, model: np.ndarray) -> float:
    m = model[plant.M_MASS]
    inertia = model[plant.M_INERTIA : plant.M_INERTIA + 3]
    v = x[plant.X_VEL : plant.X_VEL + 3]
    w = x[plant.X_RATE : plant.X_RATE + 3]
    h = -x[plant.X_POS + 2]
    return 0.5 * m * v @ v + 0.5 * inertia @ (w * w) + m * model[plant.M_GRAVITY] * h


def _free_state(rates=(2.0, -1.5, 3.0), vel=(1.0, -0.5, 0.3)) -> np.ndarray:
    x = plant.rest_state()
    x[plant.X_POS + 2] = -50.0
    x[plant.X_VEL : plant.X_VEL + 3] = vel
    x[plant.X_RATE : plant.X_RATE + 3] = rates
    return x


def test_energy_is_conserved_with_motors_off_in_free_flight():
    # Motors off, no floor: only gravity works, and the tumbling body's kinetic energy
    # moves between axes (the Euler terms). RK4 at 1 kHz over 10 s keeps the total energy
    # to 1e-9 of its value (measured: 1.8e-12).
    rig = PlantRig(x=_free_state(), ground=False)
    e0 = _energy(rig.x, rig.model)
    for _ in range(500):
        rig.step((0, 0, 0, 0))
    assert abs(_energy(rig.x, rig.model) - e0) < 1e-9 * abs(e0)
    assert rig.height_m < 50.0 - 0.5 * 9.81 * 9.0  # it did fall


def test_quaternion_stays_unit_while_tumbling_under_thrust():
    # Tumbling at 5-15 rad/s (beyond anything this vehicle flies) for 20 s, unevenly
    # thrusting: RK4 and the norm-restoring term keep |q| within 1e-9 of 1 (measured 1.4e-10).
    rig = PlantRig(x=_free_state(rates=(5.0, -3.0, 8.0)), ground=False)
    rig.x[plant.X_ROTOR : plant.X_ROTOR + 4] = OMEGA0
    worst = 0.0
    for _ in range(1000):
        rig.step((1262, 1250, 1265, 1322))
        q = rig.x[plant.X_QUAT : plant.X_QUAT + 4]
        worst = max(worst, abs(float(q @ q) - 1.0))
    assert worst < 1e-9
    assert np.abs(rig.x[plant.X_RATE : plant.X_RATE + 3]).max() > 10.0  # it did tumble


def test_rest_state_is_the_documented_height_and_an_equilibrium():
    x = plant.rest_state()
    assert -x[plant.X_POS + 2] == pytest.approx(NOMINAL.rest_height_m, abs=1e-12)
    assert NOMINAL.rest_height_m == pytest.approx(0.059 - 0.976 * 9.81 / (4 * 2393), rel=1e-12)
    dx = np.zeros(plant.STATE_SIZE)
    plant.derivative(x, 0.0, np.zeros(4), plant.nominal_model(), True, dx)
    assert np.abs(dx).max() < 1e-12


def test_resting_on_the_floor_neither_jitters_nor_creeps_for_20_s():
    rig = PlantRig()
    x0 = rig.x.copy()
    heights = []
    for _ in range(1000):
        rig.step((0, 0, 0, 0))
        heights.append(rig.height_m)
    # Bounds: 1 nm in every position and angle, 1 nm/s in speed, over 20 s.
    assert np.abs(rig.x[: plant.X_ROTOR] - x0[: plant.X_ROTOR]).max() < 1e-9
    assert np.ptp(heights) < 1e-9


def test_dropped_vehicle_settles_on_its_feet_then_stays_put():
    x = plant.rest_state()
    x[plant.X_POS + 2] = -0.15
    x[plant.X_VEL : plant.X_VEL + 3] = (0.3, -0.2, 0.0)
    half = math.radians(3.0) / 2
    x[plant.X_QUAT : plant.X_QUAT + 4] = (math.cos(half), math.sin(half), 0.0, 0.0)
    rig = PlantRig(x=x)
    for _ in range(150):  # 3 s to land and settle
        rig.step((0, 0, 0, 0))
    settled = rig.x.copy()
    for _ in range(250):  # 5 s more
        rig.step((0, 0, 0, 0))
    assert rig.height_m == pytest.approx(NOMINAL.rest_height_m, abs=1e-5)
    assert np.abs(rig.euler[:2]).max() < 1e-4
    # No creep: the feet's friction holds within 0.1 mm over 5 s; nothing moves.
    assert np.abs(rig.x[:3] - settled[:3]).max() < 1e-4
    assert np.abs(rig.x[plant.X_VEL : plant.X_VEL + 3]).max() < 1e-4


def test_takes_off_hovers_and_lands_with_a_test_controller():
    rig = PlantRig()
    heights = []
    for _ in range(250):  # 5 s towards 0.5 m
        rig.step(hover_controller(rig, 0.5))
        heights.append(rig.height_m)
    assert max(heights) > 0.4
    assert rig.height_m == pytest.approx(0.5, abs=0.1)
    for _ in range(100):  # motors off: falls onto its feet
        rig.step((0, 0, 0, 0))
    for _ in range(150):
        rig.step((0, 0, 0, 0))
    assert rig.height_m == pytest.approx(NOMINAL.rest_height_m, abs=2e-3)
    assert np.abs(rig.x[plant.X_VEL : plant.X_VEL + 3]).max() < 1e-3


def test_hover_is_an_equilibrium_and_moments_follow_the_motor_layout():
    x = plant.rest_state()[: plant.RIGID_SIZE]
    x[plant.X_POS + 2] = -1.0
    assert np.abs(plant.rigid_body_derivative(x, np.full(4, OMEGA0))).max() < 1e-12
    kt, d, k_yaw = 1.46e-5, 0.29, 3.8e-7 / 1.46e-5
    ix, iy, iz = NOMINAL.body.inertia_kgm2
    dw = 10.0
    om = np.full(4, OMEGA0)
    # Hand computation of MODEL.md's moments for one rotor faster by dw.
    dthrust = kt * ((OMEGA0 + dw) ** 2 - OMEGA0**2)
    expected = {
        0: (0.0, dthrust * d / iy, k_yaw * dthrust / iz),  # M1 front: pitch up, yaw +
        1: (dthrust * d / ix, 0.0, -k_yaw * dthrust / iz),  # M2 left: roll right
        2: (0.0, -dthrust * d / iy, k_yaw * dthrust / iz),  # M3 back
        3: (-dthrust * d / ix, 0.0, -k_yaw * dthrust / iz),  # M4 right
    }
    for motor, rates in expected.items():
        o = om.copy()
        o[motor] += dw
        dx = plant.rigid_body_derivative(x, o)
        np.testing.assert_allclose(dx[plant.X_RATE : plant.X_RATE + 3], rates, atol=1e-12)
        assert dx[plant.X_VEL + 2] == pytest.approx(-dthrust / 0.976, rel=1e-9)


def test_compiled_and_python_derivative_agree():
    model = plant.nominal_model()
    x = _free_state()
    x[plant.X_POS + 2] = -0.05  # feet in the floor
    x[plant.X_ROTOR : plant.X_ROTOR + 4] = (380.0, 410.0, 400.0, 395.0)
    target = np.array([390.0, 400.0, 405.0, 0.0])
    fast, slow = np.zeros(plant.STATE_SIZE), np.zeros(plant.STATE_SIZE)
    plant.derivative(x, 1.0, target, model, True, fast)
    plant.derivative.py_func(x, 1.0, target, model, True, slow)
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    "pwm", [0, 544, 999, 1000, 1178, 1179, 1184, 1259, 1260, 1254, 1500, 1990, 2000, 2500]
)
def test_rotor_target_is_the_static_curve_of_params(pwm):
    out = np.zeros(4)
    plant.rotor_target(np.full(4, pwm, dtype=np.int64), plant.nominal_model(), out)
    for motor in range(4):
        assert out[motor] == pytest.approx(
            float(NOMINAL.motor.omega_ss_radps(pwm, motor)), abs=1e-9
        )


def test_motor_reaches_63_percent_of_a_step_after_one_time_constant():
    rig = PlantRig(x=_free_state(rates=(0, 0, 0), vel=(0, 0, 0)), ground=False)
    target = np.zeros(4)
    plant.rotor_target(np.full(4, 1500, dtype=np.int64), rig.model, target)
    steps = round(0.16 / 0.02)  # 0.16 s; tau = 0.162 s
    for _ in range(steps):
        rig.step((1500, 1500, 1500, 1500))
    expected = target * (1.0 - math.exp(-0.16 / 0.162))
    np.testing.assert_allclose(rig.x[plant.X_ROTOR : plant.X_ROTOR + 4], expected, rtol=1e-6)


def test_latency_delays_the_command_by_whole_milliseconds():
    fast = PlantRig(x=_free_state(rates=(0, 0, 0), vel=(0, 0, 0)), ground=False)
    slow = PlantRig(effects=["latency:s=0.007"], x=fast.x.copy(), ground=False)
    fast.step((1500, 1500, 1500, 1500))
    slow.step((1500, 1500, 1500, 1500))
    target = np.zeros(4)
    plant.rotor_target(np.full(4, 1500, dtype=np.int64), fast.model, target)
    np.testing.assert_allclose(fast.x[plant.X_ROTOR], target[0] * (1 - math.exp(-0.020 / 0.162)))
    np.testing.assert_allclose(slow.x[plant.X_ROTOR], target[0] * (1 - math.exp(-0.013 / 0.162)))
