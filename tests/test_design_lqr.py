"""simulator.design against the thesis's tables 6.1, eq 6.7b, table 8.1 and the A.4 gains."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadgs.cli.design import design_results
from quadgs.reproduce import thesis_values as tv
from quadgs.simulator import design as dz
from quadgs.simulator.params import NOMINAL

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def design() -> dz.Design:
    return dz.design(NOMINAL)


@pytest.mark.parametrize("motor", range(4))
def test_table_6_1_within_half_a_percent(design: dz.Design, motor: int) -> None:
    pwm0, gain, deq = tv.TABLE_6_1[motor]
    trim = design.trim
    assert trim.pwm0_us[motor] == pytest.approx(pwm0, rel=0.005)
    assert trim.gain_radps_per_us[motor] == pytest.approx(gain, rel=0.005)
    assert trim.pwm_deq_us[motor] == pytest.approx(deq, rel=0.005)


def test_trim_puts_every_curve_at_hover_speed(design: dz.Design) -> None:
    trim = design.trim
    for i in range(4):
        omega = float(NOMINAL.motor.omega_ss_radps(trim.pwm0_us[i], i))
        assert omega == pytest.approx(trim.omega0_radps, abs=1e-6)
    # the linear map of eq 6.6 passes the same point
    np.testing.assert_allclose(
        trim.omega_linear_radps(np.array(trim.pwm0_us)), trim.omega0_radps, rtol=1e-12
    )


def test_B_of_eq_6_7b_within_two_percent(design: dz.Design) -> None:
    B_thesis = np.array(tv.EQ_6_7B)
    B = design.analytic.B
    nonzero = B_thesis != 0
    np.testing.assert_allclose(B[nonzero], B_thesis[nonzero], rtol=0.02)
    assert np.all(B[~nonzero] == 0)


def test_lever_arm_rows_of_eq_6_8b(design: dz.Design) -> None:
    np.testing.assert_allclose(
        design.analytic.D_gravity[0:2], np.array(tv.EQ_6_8B_ACCEL), rtol=0.02, atol=1e-12
    )


def test_analytic_and_numerical_linearization_agree(design: dz.Design) -> None:
    for name in ("A", "B", "C_forces", "D_forces", "C_gravity", "D_gravity"):
        a, n = getattr(design.analytic, name), getattr(design.numerical, name)
        np.testing.assert_allclose(n, a, atol=1e-7, err_msg=name)


def test_simulator_plant_linearizes_to_the_same_matrices(design: dz.Design) -> None:
    np.testing.assert_allclose(design.plant_A, design.analytic.A, atol=1e-7)
    np.testing.assert_allclose(design.plant_B, design.analytic.B, atol=1e-7)


def test_euler_model_matches_the_plant_away_from_hover() -> None:
    rng = np.random.default_rng(7)
    for _ in range(5):
        state = rng.normal(size=12) * 0.4
        omega = 400.0 + 40.0 * rng.normal(size=4)
        np.testing.assert_allclose(
            dz.plant_euler_derivative(state, omega),
            dz.euler_state_derivative(state, omega),
            atol=1e-8,
        )


@settings(max_examples=200, deadline=None)
@given(
    phi=st.floats(-3.1, 3.1),
    theta=st.floats(-1.5, 1.5),
    psi=st.floats(-3.1, 3.1),
)
def test_quaternion_round_trip_and_rotation_agree(phi: float, theta: float, psi: float) -> None:
    quat = dz.euler_to_quaternion(phi, theta, psi)
    assert np.linalg.norm(quat) == pytest.approx(1.0)
    np.testing.assert_allclose(dz.quaternion_to_euler(quat), [phi, theta, psi], atol=1e-9)
    # the quaternion's rotation (the plant's formula) is the Euler matrix of the design model
    qw, qx, qy, qz = quat
    R_quat = np.array(
        [
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
            [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
            [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)],
        ]
    )
    np.testing.assert_allclose(R_quat, dz.rotation_body_to_ned(phi, theta, psi), atol=1e-12)


def test_numerical_linearization_sees_a_changed_vehicle() -> None:
    # Twice the mass: the hover thrust doubles, so omega0 and the thrust slope change.
    heavy = replace(NOMINAL, body=replace(NOMINAL.body, mass_kg=2 * NOMINAL.body.mass_kg))
    nominal = dz.numerical_linearization(NOMINAL)
    other = dz.numerical_linearization(heavy)
    assert not np.allclose(other.B, nominal.B, rtol=0.05)
    np.testing.assert_allclose(other.B, dz.analytic_linearization(heavy).B, atol=1e-7)


def test_zoh_matches_scipy_cont2discrete(design: dz.Design) -> None:
    from scipy.signal import cont2discrete

    Ad, Bd = dz.zoh(design.A8, design.B8, 0.02)
    ref = cont2discrete((design.A8, design.B8, np.eye(8), np.zeros((8, 4))), 0.02, "zoh")
    np.testing.assert_allclose(Ad, ref[0], atol=1e-12)
    np.testing.assert_allclose(Bd, ref[1], atol=1e-12)


def test_three_fastest_poles_of_table_8_1_within_one_percent(design: dz.Design) -> None:
    thesis = np.array(tv.TABLE_8_1)[:3, 0]
    fastest = np.sort(design.poles12.real)[:3]
    np.testing.assert_allclose(fastest, thesis, rtol=0.01)
    assert np.all(design.poles12.real < 0)


def test_uv_weight_variant_reproduces_the_slow_poles() -> None:
    results = design_results(NOMINAL)
    dev = np.array(results["poles_8_1_variant_deviation_pct"])
    # 10 of 12 within 1 %; only the height pair -1.06 +- 0.96j stays about 5 % off.
    assert np.sum(dev < 1.0) == 10
    assert dev.max() < 7.0
    assert np.array(results["poles_8_1_deviation_pct"]).max() > 20.0


def test_match_poles_pairs_nearest() -> None:
    project = np.array([-1.0 + 1j, -5.0, -1.0 - 1j])
    thesis = np.array([-5.1, -1.0 - 0.9j, -1.0 + 0.9j])
    np.testing.assert_array_equal(dz.match_poles(project, thesis), [-5.0, -1.0 - 1j, -1.0 + 1j])


def test_lqrd_reproduces_every_a4_gain_above_one_within_one_percent(design: dz.Design) -> None:
    K_a4 = np.array(NOMINAL.firmware.gains)
    big = np.abs(K_a4) > 1.0
    dev = np.abs(design.K8_lqrd - K_a4) / np.abs(K_a4)
    assert dev[big].max() < 0.01
    # MODEL.md's stronger statement
    assert dev[big].max() < 0.003


def test_plain_dlqr_is_three_to_four_percent_off_on_roll_and_pitch(design: dz.Design) -> None:
    K_a4 = np.array(NOMINAL.firmware.gains)
    dev = 100 * np.abs(design.K8_dlqr - K_a4) / np.abs(K_a4)
    roll_pitch = [(0, 2), (0, 6), (1, 1), (1, 5), (2, 2), (2, 6), (3, 1), (3, 5)]
    worst = max(dev[i, j] for i, j in roll_pitch)
    assert 3.0 < worst < 4.0
    assert min(dev[i, j] for i, j in roll_pitch) > 2.0


def test_a4_gains_in_the_firmware_convention_stabilise_the_model(design: dz.Design) -> None:
    # Fly the ZOH model of eq 10.1 with the firmware's own law, servo = base - K e, e built
    # from the full state exactly as A.4 builds it; a sign or order slip would diverge.
    K_a4 = np.array(NOMINAL.firmware.gains)
    Ad, Bd = dz.zoh(design.analytic.A, design.analytic.B, 0.02)
    h_ref = 0.5
    for sign in (1.0, -1.0):
        x = dz.hover_state(0.3)
        x[9], x[10], x[11] = 0.1, -0.1, 0.2
        for _ in range(500):
            du = -sign * K_a4 @ dz.firmware_error(x, h_ref)
            x = Ad @ x + Bd @ du
        e = dz.firmware_error(x, h_ref)
        if sign > 0:
            assert np.abs(e).max() < 1e-3
        else:
            assert np.abs(e).max() > 1.0
    assert np.array_equal(dz.firmware_error(x, h_ref)[[0, 1, 2, 3]], x[[2, 3, 4, 5]])


def test_sensor_output_rejects_an_unknown_accelerometer() -> None:
    with pytest.raises(dz.DesignError, match="'specific'"):
        dz.sensor_output(dz.hover_state(), np.full(4, 400.0), NOMINAL, "specific")


def test_discrete_closed_loop_is_stable(design: dz.Design) -> None:
    assert np.abs(design.poles8_lqrd).max() < 1.0
    assert np.abs(design.poles8_dlqr).max() < 1.0
    assert np.abs(np.linalg.eigvals(design.Ad8)).min() == pytest.approx(1.0)


def test_lqrd_cost_discretisation_matches_a_quadrature(design: dz.Design) -> None:
    # Integrate e^{Ft}' W e^{Ft} over one period by Simpson's rule: the Van Loan blocks must agree.
    from scipy.linalg import expm

    A, B = design.A8, design.B8
    Q, R = np.diag(dz.Q_EQ_10_3), np.diag(dz.R_EQ_10_3)
    c = dz.discretize_cost(A, B, Q, R, 0.02)
    F = np.zeros((12, 12))
    F[:8, :8], F[:8, 8:] = A, B
    W = np.zeros((12, 12))
    W[:8, :8], W[8:, 8:] = Q, R
    ts = np.linspace(0, 0.02, 41)
    vals = np.array([expm(F * t).T @ W @ expm(F * t) for t in ts])
    h = ts[1] - ts[0]
    integral = h / 3 * (vals[0] + vals[-1] + 4 * vals[1:-1:2].sum(0) + 2 * vals[2:-1:2].sum(0))
    np.testing.assert_allclose(c.Qd, integral[:8, :8], atol=1e-9)
    np.testing.assert_allclose(c.Nd, integral[:8, 8:], atol=1e-9)
    np.testing.assert_allclose(c.Rd, integral[8:, 8:], atol=1e-9)
    assert np.abs(c.Nd).max() > 1e-6


def test_observability_and_controllability(design: dz.Design) -> None:
    lin = design.analytic
    rank_f, seen_f = dz.observable_states(lin.A, lin.C_forces)
    rank_g, seen_g = dz.observable_states(lin.A, lin.C_gravity)
    assert (rank_f, tuple(dz.STATE_NAMES[i] for i in seen_f)) == (
        4,
        tv.OBSERVABLE_STATES["forces"],
    )
    assert (rank_g, tuple(dz.STATE_NAMES[i] for i in seen_g)) == (
        6,
        tv.OBSERVABLE_STATES["gravity"],
    )
    assert dz.controllability_rank(lin.A, lin.B) == 12
    # a motor that does nothing leaves the body uncontrollable in some direction
    B_dead = lin.B.copy()
    B_dead[:, 1:] = 0
    assert dz.controllability_rank(lin.A, B_dead) < 12


def test_cli_design_writes_the_contract_json(tmp_path: Path) -> None:
    out = tmp_path / "design.json"
    proc = subprocess.run(
        [sys.executable, "-m", "quadgs.cli", "design", "--json", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Table 6.1" in proc.stdout and "lqrd" in proc.stdout
    data = json.loads(out.read_text())
    assert len(data["table_6_1"]) == 4
    assert set(data["table_6_1"][0]) >= {"pwm0_us", "gain", "pwm_deq_us"}
    assert np.array(data["B"]).shape == (12, 4)
    assert np.array(data["poles_8_1"]).shape == (12, 2)
    assert np.array(data["firmware_gains"]).shape == (4, 8)


def test_cli_design_unwritable_json_is_one_line(tmp_path: Path) -> None:
    out = tmp_path / "missing_dir" / "design.json"
    proc = subprocess.run(
        [sys.executable, "-m", "quadgs.cli", "design", "--json", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert str(out) in proc.stderr
    assert "Traceback" not in proc.stderr
