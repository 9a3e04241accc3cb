"""The nominal parameters against the numbers MODEL.md prints.

MODEL.md's coefficients were obtained by refitting table 5.2; params.py recomputes them from
the table, so these tests catch a transcription error in either the table or the procedure.
"""

import math

import numpy as np
import pytest

from quadgs.simulator.params import NOMINAL, MotorParams, VehicleParams, fit_static_curves

# MODEL.md, "Static curves": a, b, c for M1, M2, M4 (M3 is derived from its trim).
MODEL_CARD_CURVES = {
    0: (-2.45238095e-03, 8.68871429, -6634.84762),
    1: (-2.30571429e-03, 8.32714286, -6401.55000),
    3: (-2.17523810e-03, 8.29347619, -6759.76429),
}


@pytest.mark.parametrize("motor", sorted(MODEL_CARD_CURVES))
def test_static_curve_fit_reproduces_the_model_card(motor):
    a, b, c = MODEL_CARD_CURVES[motor]
    m = NOMINAL.motor
    assert m.curve_a[motor] == pytest.approx(a, rel=1e-7)
    assert m.curve_b[motor] == pytest.approx(b, rel=1e-7)
    assert m.curve_c[motor] == pytest.approx(c, rel=1e-7)


def test_motor_3_passes_its_table_6_1_trim_with_its_slope():
    m = NOMINAL.motor
    omega = float(m.omega_ss_radps(1265.9, 2))
    slope = 2 * m.curve_a[2] * 1265.9 + m.curve_b[2]
    assert omega == pytest.approx(NOMINAL.hover_omega_radps, rel=1e-9)
    assert slope == pytest.approx(3.47, rel=1e-9)
    assert m.curve_a[2] == pytest.approx(-3.37190476e-03, rel=1e-6)


def test_hover_speed_and_rest_height():
    assert NOMINAL.hover_omega_radps == pytest.approx(404.9, abs=0.05)
    # MODEL.md: at rest the centre of mass is at h_feet - m g0 / (4 K_spring) = 0.058 m.
    assert NOMINAL.rest_height_m == pytest.approx(0.059 - 0.976 * 9.81 / (4 * 2393), rel=1e-12)
    assert NOMINAL.rest_height_m == pytest.approx(0.058, abs=0.0005)
    assert NOMINAL.rotor.yaw_arm_m == pytest.approx(0.026, abs=0.0002)


def test_static_curve_dead_zone_saturation_and_vertex():
    m = NOMINAL.motor
    for motor, dead_us in enumerate(m.dead_zone_us):
        assert float(m.omega_ss_radps(dead_us - 1, motor)) == 0.0
        # The card's curve jumps from 0 to 120-240 rad/s at the dead zone (table 5.2).
        assert 100.0 < float(m.omega_ss_radps(dead_us, motor)) < 260.0
    u = np.arange(900, 2101, 1.0)
    for motor in range(4):
        omega = m.omega_ss_radps(u, motor)
        assert np.all(np.diff(omega) >= 0), "the curve is held at its vertex, never falls"
        assert np.all(omega[u >= 2000] == omega[u == 2000][0]), "saturation at 2000 us"
        assert np.all(omega[u <= 1000] == 0.0)


def test_curves_follow_the_hover_speed_they_are_fitted_for():
    heavier = fit_static_curves(MotorParams(), hover_omega_radps=420.0)
    assert float(heavier.omega_ss_radps(1265.9, 2)) == pytest.approx(420.0, rel=1e-9)
    # Only motor 3 is tied to the hover speed; the others are pure fits of table 5.2.
    assert heavier.curve_c[0] == NOMINAL.motor.curve_c[0]


def test_parameters_are_frozen_and_varied_by_replace():
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):
        NOMINAL.body.mass_kg = 1.0  # type: ignore[misc]
    heavier = dataclasses.replace(NOMINAL, body=dataclasses.replace(NOMINAL.body, mass_kg=1.026))
    assert isinstance(heavier, VehicleParams)
    assert heavier.hover_omega_radps == pytest.approx(
        math.sqrt(1.026 * 9.81 / (4 * 1.46e-5)), rel=1e-12
    )
