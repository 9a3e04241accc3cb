"""The rate side of the joint search beside a strong moment (docs/analyzer.md, "Rates beside
a strong moment"): the gyro readings as a rate scale's column, the noise model read again
from what the accepted effects leave, and the floor a strong effect sets."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from sim_support import attitude_doublets_35s

from quadgs.analyzer import core, registry
from quadgs.analyzer.effects import Candidate, Design, gravity_reference, measured_rate_design
from quadgs.analyzer.fit import Stack, prepare_channel
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import Basis
from quadgs.analyzer.nominal import ThesisTwin
from quadgs.analyzer.scenarios import commands_for
from quadgs.analyzer.select import final_fit, fit_candidate
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate
from quadgs.simulator.params import NOMINAL

DURATION_S = 40.0
DOUBLET_RAD = math.radians(6.0)


def _doublets(t: float) -> tuple[float, float, float]:
    """Hover at 0.5 m with alternating roll and pitch doublets (0.5 s half period)."""
    if t < 2.0 or t >= DURATION_S - 2.0:
        return 0.0, 0.0, 0.0
    if 5.0 <= t < DURATION_S - 5.0:
        k = int((t - 5.0) // 0.5)
        value = DOUBLET_RAD if k % 2 == 0 else -DOUBLET_RAD
        return (value, 0.0, 0.5) if (k // 4) % 2 == 0 else (0.0, value, 0.5)
    return 0.0, 0.0, 0.5


def _fly(path, *effects: str) -> None:
    commands = commands_for(_doublets, DURATION_S)
    simulate(commands, DURATION_S, seed=7, effects=parse_effects(effects)).write_recording(path)


def test_a_gyro_scale_beside_blade_flapping_is_read_once_the_noise_model_is_the_noise(
    tmp_path,
):
    path = tmp_path / "flapping.csv"
    _fly(path, "blade_flapping:k_f=1.5e-5", "gyro_scale:x=1.08,y=1.08,z=1.08")
    twin = ThesisTwin(NOMINAL)
    basis = twin.basis(load_flight(path, NOMINAL))
    cands = {c.label: c for c in twin.candidates(basis)}
    stack = Stack(basis.channels)
    flap = fit_candidate(stack, basis, cands["blade_flapping"], [])
    # The nominal residual is the flapping moment: the roll rate's filter nearly a difference.
    assert stack.preps["p"].ar[0] > 0.5
    refiltered = core._refiltered(basis, stack, [flap.term], final_fit(stack, [flap.term]).beta)
    assert refiltered is not None
    assert abs(refiltered.preps["p"].ar[0]) < 0.3
    for key in [k for k in basis.cache if isinstance(k, tuple) and k[:1] == ("term",)]:
        del basis.cache[key]
    flap = fit_candidate(refiltered, basis, cands["blade_flapping"], [])
    scale = fit_candidate(refiltered, basis, cands["gyro_scale"], [flap.term])
    found, _ = scale.term.cand.parameters(basis, None, scale.beta, scale.beta, 0.0)
    # Built from the nominal model's rate, the column follows the flapping moment that the
    # controller answers, and the pitch scale read 1.054; from the readings it is the scale.
    assert found["x"] == pytest.approx(1.08, abs=0.02)
    assert found["y"] == pytest.approx(1.08, abs=0.02)


def test_a_delay_beside_a_weak_motor_is_not_held_under_the_motors_floor(tmp_path):
    path = tmp_path / "weak_motor.csv"
    _fly(path, "motor_gain:motor=1,scale=0.95", "latency:s=0.015")
    result = core.analyze(path, closed_loop=False)
    found = {f.effect: f.parameters for f in result.findings}
    assert found["motor_gain"]["scale"] == pytest.approx(0.95, abs=0.01)
    # The weak motor's trimmed moment gains about a million; the delay's columns share
    # little of it, so 1 % of it is not the delay's floor.
    assert found["latency"]["s"] == pytest.approx(0.015, abs=0.004)
    assert set(found) == {"motor_gain", "latency"}


def test_the_held_out_improvement_of_flapping_is_its_coefficient_not_its_spline(tmp_path):
    # Blade flapping brings a spline of the slow moments as nuisance (one column per 4 s and
    # axis), set on each held-out block by the block's own data. Against the bare nominal
    # model that in-sample fit counted as held-out improvement: the roll rate's RMS read
    # 0.52 -> 0.068 rad/s, of which the spline alone gives 0.52 -> 0.076.
    path = tmp_path / "flapping.csv"
    _fly(path, "blade_flapping:k_f=1.5e-5", "gyro_scale:x=1.08,y=1.08,z=1.08")
    result = core.analyze(path, closed_loop=False)
    flap = next(f for f in result.findings if f.effect == "blade_flapping")
    for axis in ("p", "q"):
        assert flap.fit_after[axis] < flap.fit_before[axis] < 1.5 * flap.fit_after[axis], axis


@dataclass
class _EveryAxisInertia(Candidate):
    """One inertia scale on the roll, pitch and yaw readings, refused where the take-off
    turn reads the same share (a gyro scale's mark): the variant tried on the standard set
    (docs/analyzer.md), whose refusal let the roll and pitch inertia past the preference."""

    def design(self, basis: Basis, theta: object) -> Design:
        rates = measured_rate_design(basis, ("p", "q", "r"))
        column = {name: v for part in rates.linear for name, v in part.items()}
        return Design([column], None, rates.instruments)

    def implausible(self, basis, theta, beta, se):
        turn = basis.channels["heading_turn"]
        prep = prepare_channel(turn)
        x, y = prep.apply(basis.psi_gyro_deg[turn.rows]), prep.apply(turn.y)
        share = float(x @ y / (x @ x))
        share_se = float(np.sqrt(np.sum((y - share * x) ** 2) / (len(y) - 1) / (x @ x)))
        if abs(share) > 3 * share_se and abs(share - beta[0]) < 3 * np.hypot(share_se, se[0]):
            return "the take-off turn reads the same scale"
        return ""


def test_a_gyro_scale_keeps_its_preference_when_another_inertia_variant_is_refused(tmp_path):
    # Set down facing east: the take-off turn reads the yaw gyro's scale, so the every-axis
    # inertia (the round's best gain, 275) is refused as not physical. The roll and pitch
    # inertia (224) and the gyro scale (223) are then tied, and the registry prefers the
    # gyro scale; compared with the refused variant alone the preference lapsed, and the
    # flight was named inertia, soft iron and a yaw torque.
    path = tmp_path / "east.csv"
    commands = commands_for(attitude_doublets_35s, 35.0)
    effects = parse_effects(["gyro_scale:x=1.08,y=1.08,z=1.08"])
    simulate(commands, 35.0, seed=40, effects=effects, heading_deg=90.0).write_recording(path)
    every = _EveryAxisInertia("inertia", "all axes", ("ix", "iy", "iz"), "p", "tilt", "", "moment")
    library = [every, *registry.library()]
    result = core.analyze(path, closed_loop=False, set_down_heading_deg=90.0, candidates=library)
    assert result.verdict == ["gyro_scale"]
    for finding in result.findings:
        for value in finding.parameters.values():
            assert value == pytest.approx(1.0, abs=1e-9) or value == pytest.approx(1.08, abs=0.02)


def _slow_doublets(t: float) -> tuple[float, float, float]:
    """Hover at 0.5 m with 5 deg roll and pitch doublets of 1.5 s half period: speeds of
    about a metre per second, which a drag's time constant of a few seconds shapes."""
    if t < 2.0 or t >= DURATION_S - 2.0:
        return 0.0, 0.0, 0.0
    if 5.0 <= t < DURATION_S - 5.0:
        k = int((t - 5.0) // 1.5)
        value = math.radians(5.0) if k % 2 == 0 else -math.radians(5.0)
        return (value, 0.0, 0.5) if (k // 2) % 2 == 0 else (0.0, value, 0.5)
    return 0.0, 0.0, 0.5


def test_blade_flapping_beside_drag_meets_the_velocity_the_drag_leaves(tmp_path):
    path = tmp_path / "flapping_drag.csv"
    commands = commands_for(_slow_doublets, DURATION_S)
    effects = parse_effects(["blade_flapping:k_f=1.8e-5", "drag:c=0.21"])
    simulate(commands, DURATION_S, seed=7, effects=effects).write_recording(path)
    result = core.analyze(path, closed_loop=False)
    found = {f.effect: f.parameters for f in result.findings}
    # Against the tilt's plain integral the flapping column missed the velocity that the
    # drag slows within m / c (3.4 s read here), and what it left was named a slower motor
    # on every rotor (0.27 s) and a yaw torque.
    assert found["blade_flapping"]["k_f"] == pytest.approx(1.8e-5, rel=0.1)
    assert "drag" in found
    assert not {"motor_lag", "yaw_torque"} & set(found)


def test_a_specific_force_accelerometer_leaves_a_rate_scale_tied_with_an_inertia(tmp_path):
    # The x and y accelerometers of a drag that reads as specific force see the tilt only
    # low-passed with m / c: no gravity reference to hold the gyro integral against. The
    # gyro scale's tilt column then fitted what the drag model leaves, and the flight was
    # named an inertia with no tie, as if the accelerometers had told the two apart.
    plain, dragged = tmp_path / "plain.csv", tmp_path / "drag.csv"
    _fly(plain, "inertia:scale=1.15")
    _fly(dragged, "drag:c=0.25,specific_force=1", "inertia:scale=1.15")
    assert gravity_reference(ThesisTwin(NOMINAL).basis(load_flight(plain, NOMINAL)))
    assert not gravity_reference(ThesisTwin(NOMINAL).basis(load_flight(dragged, NOMINAL)))
    result = core.analyze(dragged, closed_loop=False)
    scales = [f for f in result.findings if f.effect in ("gyro_scale", "inertia")]
    assert len(scales) == 1, result.verdict
    other = {"gyro_scale": "inertia", "inertia": "gyro_scale"}[scales[0].effect]
    assert other in scales[0].indistinguishable_from
