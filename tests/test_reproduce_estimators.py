"""The chapter-9 estimators: one interface, their defining behaviour, and real recordings."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from quadgs.protocol.recording import read_recording
from quadgs.protocol.uplink import Var, axis_to_value, height_ref_to_value
from quadgs.reproduce import estimators as est_mod
from quadgs.simulator.batch import simulate
from quadgs.simulator.design import rotation_body_to_ned
from quadgs.simulator.params import NOMINAL

G0 = NOMINAL.body.gravity_mps2
T = NOMINAL.firmware.period_s


def static_samples(
    phi: float, theta: float, psi: float, n: int, gyro_bias=(0.0, 0.0, 0.0)
) -> list[est_mod.SensorSample]:
    """A craft held still at an attitude: gravity in body axes, 2-axis heading, biased gyros."""
    R = rotation_body_to_ned(phi, theta, psi)
    accel = R.T @ np.array([0.0, 0.0, G0])
    north = R.T @ np.array([1.0, 0.0, 0.0])
    heading = math.atan2(-north[1], north[0])
    return [
        est_mod.SensorSample(k * T, np.array(gyro_bias, dtype=float), accel, heading, None)
        for k in range(n)
    ]


def run(est: est_mod.Estimator, samples: list[est_mod.SensorSample]) -> np.ndarray:
    est.reset()
    return np.array([[a.phi_rad, a.theta_rad, a.psi_rad] for a in map(est.update, samples)])


def test_every_estimator_has_the_one_interface() -> None:
    assert list(est_mod.ESTIMATORS) == [
        "first_complementary",
        "passive_complementary",
        "passive_bias",
        "linear_kalman",
        "improved_kalman",
        "ekf",
        "ekf_bias",
    ]
    for name, cls in est_mod.ESTIMATORS.items():
        est = est_mod.make_estimator(name)
        assert isinstance(est, cls) and est.name == name and est.label
        out = est.update(static_samples(0.0, 0.0, 0.0, 1)[0])
        assert isinstance(out, est_mod.Attitude)


@pytest.mark.parametrize("name", list(est_mod.ESTIMATORS))
def test_a_still_tilted_craft_is_found(name: str) -> None:
    truth = np.array([0.2, -0.1, 0.5])
    out = run(est_mod.make_estimator(name), static_samples(*truth, n=1500))
    err_deg = np.degrees(np.abs(est_mod.wrap_angle(out[-1] - truth)))
    # The Kalman filters model a_y = g phi and a_x = -g theta (small angles) and take the
    # 2-axis compass's heading for psi, which a tilted craft reads about 0.5 deg off; the
    # linear ones also read N_y = -sin psi as -psi (1.2 deg short at 0.5 rad). The
    # complementary filters compare whole vectors and are exact.
    kalman = name in ("linear_kalman", "improved_kalman", "ekf", "ekf_bias")
    limit = [0.5, 0.5, 1.5] if kalman else [0.3, 0.3, 0.3]
    assert np.all(err_deg < limit), err_deg


@pytest.mark.parametrize("name", list(est_mod.ESTIMATORS))
def test_reset_makes_runs_repeatable_and_instances_independent(name: str) -> None:
    samples = static_samples(0.1, 0.05, -0.3, 200, gyro_bias=(0.01, -0.02, 0.03))
    a, b = est_mod.make_estimator(name), est_mod.make_estimator(name)
    first = run(a, samples)
    run(b, samples[:50])  # another instance's state must not leak into a
    np.testing.assert_array_equal(run(a, samples), first)


def test_the_linear_filters_cannot_pass_one_radian_of_yaw_but_the_ekf_can() -> None:
    samples = static_samples(0.0, 0.0, 1.3, 1500)
    improved = run(est_mod.ImprovedKalman(), samples)[-1, 2]
    ekf = run(est_mod.ExtendedKalman(), samples)[-1, 2]
    assert improved == pytest.approx(math.sin(1.3), abs=0.01)  # 9.2.4's 57-degree bound
    assert ekf == pytest.approx(1.3, abs=0.005)


def test_passive_filter_steady_error_is_bias_over_gain() -> None:
    # dR/dt = R [Omega + k_P k_a (v x v^)]: a roll-rate bias b leaves phi off by b / (k_P k_a).
    b = 0.02
    out = run(
        est_mod.PassiveComplementary(), static_samples(0.0, 0.0, 0.0, 1500, gyro_bias=(b, 0, 0))
    )
    expected = math.asin(b / (est_mod.PASSIVE_K_P * est_mod.PASSIVE_K_ACCEL))
    assert out[-1, 0] == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize("name", ["passive_bias", "ekf_bias"])
def test_bias_estimating_filters_remove_a_constant_gyro_bias(name: str) -> None:
    bias = (0.03, -0.03, 0.05)
    out = run(est_mod.make_estimator(name), static_samples(0.0, 0.0, 0.0, 3000, gyro_bias=bias))
    plain = run(
        est_mod.make_estimator("passive_complementary" if name == "passive_bias" else "ekf"),
        static_samples(0.0, 0.0, 0.0, 3000, gyro_bias=bias),
    )
    assert np.degrees(np.abs(out[-1])).max() < 0.1
    assert np.degrees(np.abs(plain[-1])).max() > 0.3


def test_first_filter_low_pass_has_the_chapter_time_constant() -> None:
    # Level for a while, then the accelerometer says 0.1 rad of roll with no gyro motion:
    # the estimate follows the low-pass branch, 63 % after tau = 0.8 s.
    level = static_samples(0.0, 0.0, 0.0, 100)
    tilted = static_samples(0.1, 0.0, 0.0, 200)
    samples = level + [
        est_mod.SensorSample((100 + k) * T, s.gyro_radps, s.accel_mps2, s.heading_rad)
        for k, s in enumerate(tilted)
    ]
    out = run(est_mod.FirstComplementary(), samples)
    k_tau = 100 + round(est_mod.FIRST_FILTER_TIME_CONSTANT_S / T)
    assert out[k_tau, 0] == pytest.approx(0.1 * (1 - math.exp(-1)), rel=0.03)


def test_unknown_estimator_name_is_a_clear_error() -> None:
    with pytest.raises(est_mod.EstimatorInputError, match=r"unknown estimator 'kalman'.*ekf"):
        est_mod.make_estimator("kalman")


#: The fixture flight's manoeuvres: (axis 0 roll / 1 pitch / 2 yaw, start [s], end [s]).
#: Full-stick roll and pitch steps (10 deg), and the yaw loop turning the vehicle from its
#: 40 deg power-on heading to north after take-off.
MANOEUVRES = ((0, 8.0, 12.0), (1, 14.0, 18.0), (2, 3.0, 6.0))
#: In a manoeuvre an estimator's rms error stays under this fraction of the truth's own rms
#: (what an estimator that always said 0 would score).
FOLLOW_RATIO = 0.6


@pytest.fixture(scope="module")
def flight_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A v2 flight with roll, pitch and yaw manoeuvres, recorded as the station would."""
    cmds = [
        (1.5, Var.HEIGHT, height_ref_to_value(0.0)),
        (2.0, Var.MOTORS, 1),
        (3.0, Var.HEIGHT, height_ref_to_value(0.5)),
        (8.0, Var.ROLL, axis_to_value(1.0)),
        (12.0, Var.ROLL, axis_to_value(0.0)),
        (14.0, Var.PITCH, axis_to_value(-1.0)),
        (18.0, Var.PITCH, axis_to_value(0.0)),
    ]
    cmds += [(float(t), Var.HEARTBEAT, 0) for t in np.arange(1.0, 22.0, 0.3)]
    path = tmp_path_factory.mktemp("rec") / "flight.csv"
    result = simulate(sorted(cmds), 22.0, firmware="v2", truth=True, heading_deg=40.0)
    result.write_recording(path)
    return path


def _truth(rec) -> np.ndarray:
    return np.column_stack([rec.data[f"true_{a}"] for a in ("phi", "theta", "psi")])


def _manoeuvre_ratios(rec, est: np.ndarray) -> np.ndarray:
    """Per manoeuvre: the estimate's rms error over the truth's rms in that window [-]."""
    truth, t_s = _truth(rec), rec.data["t_ms"] / 1000.0
    ratios = []
    for axis, start_s, end_s in MANOEUVRES:
        inside = (t_s >= start_s) & (t_s < end_s)
        error = est_mod.wrap_angle(est[inside, axis] - truth[inside, axis])
        ratios.append(np.sqrt(np.mean(error**2)) / np.sqrt(np.mean(truth[inside, axis] ** 2)))
    return np.array(ratios)


@pytest.mark.parametrize("name", list(est_mod.ESTIMATORS))
def test_estimators_follow_a_simulated_recording(flight_recording: Path, name: str) -> None:
    rec = read_recording(flight_recording)
    truth = _truth(rec)
    est = np.column_stack(est_mod.run_estimator(name, rec))
    assert est.shape == truth.shape
    rms_deg = np.degrees(np.sqrt(np.mean(est_mod.wrap_angle(est - truth) ** 2, axis=0)))
    assert np.all(rms_deg < [5.0, 5.0, 4.0]), rms_deg
    # Each manoeuvre is followed, not just sat out near 0: the error is a fraction of the
    # motion (0.14-0.53 measured; an estimate of 0 scores 1).
    ratios = _manoeuvre_ratios(rec, est)
    assert np.all(ratios < FOLLOW_RATIO), ratios
    for i in (0, 1):  # the firmware's own EKF reaches 0.84 and 0.74 on this flight
        assert np.corrcoef(est[:, i], truth[:, i])[0, 1] > 0.5


def test_estimators_take_a_recording_at_a_telemetry_divider(flight_recording: Path) -> None:
    # Every other row, as a station logging at divider 2 keeps them: 40 ms steps.
    full = read_recording(flight_recording)
    half = type(full)(
        path=full.path,
        meta=full.meta,
        columns=full.columns,
        data={k: v[::2] for k, v in full.data.items()},
    )
    truth = _truth(half)
    for name in est_mod.ESTIMATORS:
        est = np.column_stack(est_mod.run_estimator(name, half))
        rms_deg = np.degrees(np.sqrt(np.mean(est_mod.wrap_angle(est - truth) ** 2, axis=0)))
        # The linear filter integrates the PWM through its model: held over 40 ms it sees
        # half the command changes, and its pitch error doubles (about 8 deg rms, as large
        # as the pitch step itself), so only its roll and yaw manoeuvres are judged.
        limit = [10.0, 12.0, 4.0] if name == "linear_kalman" else [5.0, 5.0, 4.0]
        assert np.all(rms_deg < limit), (name, rms_deg)
        ratios = _manoeuvre_ratios(half, est)
        judged = [0, 2] if name == "linear_kalman" else [0, 1, 2]
        assert np.all(ratios[judged] < FOLLOW_RATIO), (name, ratios)


def test_run_estimator_names_the_recording_when_columns_are_missing(tmp_path: Path) -> None:
    path = tmp_path / "basic.csv"
    path.write_text("# format: quadrec/1\nt_ms,z,w\n0,0.06,0.0\n20,0.06,0.0\n")
    rec = read_recording(path)
    with pytest.raises(est_mod.EstimatorInputError, match=r"basic\.csv.*full profile.*heading"):
        est_mod.run_estimator("ekf", rec)
