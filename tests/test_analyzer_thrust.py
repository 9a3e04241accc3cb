"""The height and thrust candidates on short flights: what each models beyond the height."""

from __future__ import annotations

import numpy as np
import pytest
from sim_support import HOVER_DOUBLETS

from quadgs.analyzer.core import analyze
from quadgs.analyzer.fit import Stack, prepare_channel
from quadgs.analyzer.flight import load_flight, runs
from quadgs.analyzer.model import Basis
from quadgs.analyzer.registry import library
from quadgs.analyzer.scenarios import commands_for
from quadgs.analyzer.select import Base, _same_residual, fit_candidate
from quadgs.effects import parse_effects
from quadgs.effects.mass import Mass
from quadgs.simulator.batch import simulate
from quadgs.simulator.params import NOMINAL
from quadgs.simulator.scripts import Script, Segment

LOW_DOUBLETS_S = 30.0


def _low_doublets(t: float) -> tuple[float, float, float]:
    """6 deg roll and pitch doublets, alternately at 0.18 m and 0.45 m for 8 s each."""
    if t < 2.0 or t >= LOW_DOUBLETS_S - 4.0:
        return 0.0, 0.0, 0.0
    height_m = 0.18 if (t // 8.0) % 2 == 0 else 0.45
    phase_s = t % 4.0
    amp_rad = float(np.radians(6.0))
    value = amp_rad if 1.0 <= phase_s < 1.8 else (-amp_rad if 1.8 <= phase_s < 2.6 else 0.0)
    return (value, 0.0, height_m) if int(t // 4.0) % 2 == 0 else (0.0, value, height_m)


@pytest.mark.timeout(600)
def test_the_ground_effect_explains_its_roll_and_pitch_moments_on_held_out_time(tmp_path):
    # Near the floor each rotor's gain scales its share of the control moment and the lower
    # rotor of a tilted vehicle lifts more. A candidate that models only the height leaves
    # those moments to an inertia or a centre-of-mass offset stand-in.
    path = tmp_path / "low.csv"
    commands = commands_for(_low_doublets, LOW_DOUBLETS_S)
    effects = parse_effects(["ground_effect:k=2"])
    simulate(commands, LOW_DOUBLETS_S, seed=12, effects=effects).write_recording(path)
    result = analyze(path, closed_loop=False)
    assert result.verdict == ["ground_effect"]
    (finding,) = result.findings
    assert finding.parameters["k"] == pytest.approx(2.0, rel=0.1)
    # Measured: q 0.113 -> 0.097 rad/s^2 and p 0.082 -> 0.079 on held-out blocks. (Before
    # the moments were tested with the height, 0.091 and 0.072: as a nuisance column they
    # were refitted on each held-out block itself, now they are predicted from the others.)
    for axis in ("p", "q"):
        assert finding.fit_after[axis] < 0.97 * finding.fit_before[axis], axis
    assert not [
        u for u in result.unexplained if u["channel"] in ("p", "q") and u["variable"] == "height"
    ]


@pytest.mark.timeout(300)
def test_a_payload_changes_only_while_the_vehicle_sits_on_the_floor(tmp_path):
    # A mass step free to fall anywhere in flight stood in for a weak motor's or a gyro
    # error's thrust deficit over part of the multi-effect flights: it is offered only at
    # the take-off that follows a landing.
    script = Script(
        48.0,
        (
            Segment("ground", 0.0, 2.5),
            Segment("hover", 2.5, 18.0, (0.4,)),
            Segment("ground", 18.0, 27.0),
            Segment("hover", 27.0, 40.0, (0.5,)),
            Segment("ground", 40.0, 48.0),
        ),
    )
    path = tmp_path / "hops.csv"
    simulate(list(script.commands()), script.duration_s, seed=5).write_recording(path)
    basis = Basis(load_flight(path, NOMINAL), NOMINAL)
    assert len(runs(basis.flight.airborne)) == 2
    grid = Mass("mass").grid(basis)
    assert grid[0] is None
    (change_s,) = grid[1:]
    assert 27.0 < change_s < 31.0


def test_a_tie_needs_a_residual_both_effects_explain():
    # Seen on the multi set: a range offset at rest "tied" with a slower motor, a
    # specific-force accelerometer with a ground effect, because their gains came within
    # the margin; neither can stand for the other, and the experiment named was useless.
    offset, scale = (c for c in library() if c.effect == "rangefinder_bias")
    (lag,) = (c for c in library() if c.label == "motor_lag (all motors)")
    assert not _same_residual(offset, lag)
    assert _same_residual(scale, lag)  # the scale is read in flight, as a lag is
    assert not _same_residual("accel_specific_force", "ground_effect")
    assert not _same_residual("mag_inclination", "mass")
    assert _same_residual("motor_gain", "com_offset")
    assert _same_residual("inertia", "ground_effect")  # its moments: a minor channel
    # Declared in the registry: the compass at rest against its error at the turn.
    assert _same_residual("compass_bias", "compass_soft_iron")


def _hover_doublets(tmp_path, effects: list[str], seed: int):
    path = tmp_path / f"hover_doublets_{seed}_{'_'.join(e.split(':')[0] for e in effects)}.csv"
    simulate(
        list(HOVER_DOUBLETS.commands()),
        HOVER_DOUBLETS.duration_s,
        seed=seed,
        effects=parse_effects(effects),
    ).write_recording(path)
    return path


@pytest.mark.timeout(300)
def test_the_ground_effect_at_hover_height_is_read_from_its_moments_too(tmp_path):
    # At 0.45 m the gain is 0.3 % of the thrust at k = 0.6, a few grams of payload beside a
    # 60 g lighter vehicle: the height column alone gained too little to pass, and only
    # its moments (the lower rotor of a tilted vehicle lifting more) carried the evidence.
    path = _hover_doublets(tmp_path, ["ground_effect:k=0.6", "mass:delta_kg=-0.06"], seed=3)
    result = analyze(path, closed_loop=False)
    assert sorted(result.verdict) == ["ground_effect", "mass"]
    found = {f.effect: f.parameters for f in result.findings}
    assert found["mass"]["delta_kg"] == pytest.approx(-0.06, abs=0.01)
    assert 0.3 < found["ground_effect"]["k"] < 1.2


@pytest.mark.timeout(300)
def test_a_payload_leaves_the_height_evidence_of_a_sagging_pack(tmp_path):
    # Three thrust effects at once: with the height's whitening filter estimated on a
    # residual that was mostly the payload's and the pack's slow accelerations, the filter
    # took most of their evidence; the payload took the 1.7 % the pack lost (0.050 kg read)
    # and the pack was missed. Then, with the gyros' noise model re-read from the accepted
    # model's residual, the weak motor's chi-square grew to 7.5e6 and a floor of 1 % of it
    # (times the sag's resemblance, 0.25) to 18 800 over the sag's gain of 386; the floor
    # now compares signals in the channels' own time course, where the sag is 6.9 % of the
    # motor along its ramp.
    effects = [
        "motor_gain:motor=2,scale=0.96",
        "battery_sag:rate_per_s=0.0003",
        "mass:delta_kg=0.04",
    ]
    result = analyze(_hover_doublets(tmp_path, effects, seed=5), closed_loop=False)
    assert sorted(result.verdict) == ["battery_sag", "mass", "motor_gain"]
    found = {f.effect: f.parameters for f in result.findings}
    assert found["mass"]["delta_kg"] == pytest.approx(0.04, abs=0.01)


def test_the_whitening_filter_is_the_noise_not_the_effect(tmp_path):
    # The height channel's AR(2) filter was estimated from the nominal residual, which on a
    # flight with a payload or a sagging pack is mostly their slow acceleration: the filter
    # came out near a unit root (coefficients summing to 0.95 and 0.90 here, 0 on the
    # nominal flight) and whitened their own evidence away. Estimated on the residual less
    # a quadratic per segment, it is close to the noise's.
    for effects in ([], ["mass:delta_kg=0.05"], ["battery_sag:rate_per_s=0.0005"]):
        basis = Basis(load_flight(_hover_doublets(tmp_path, effects, seed=8), NOMINAL), NOMINAL)
        ar = prepare_channel(basis.channels["z"]).ar
        assert abs(ar.sum()) < (0.15 if not effects else 0.5), (effects, ar)


@pytest.mark.timeout(300)
def test_a_payload_is_read_as_its_mass_not_the_linearised_coefficient(tmp_path):
    # The mass column is the acceleration's derivative at the nominal mass; its coefficient
    # is m dm / (m + dm), which read as dm itself was 9 % short of a 100 g payload.
    result = analyze(_hover_doublets(tmp_path, ["mass:delta_kg=0.1"], seed=6), closed_loop=False)
    assert result.verdict == ["mass"]
    assert result.findings[0].parameters["delta_kg"] == pytest.approx(0.1, abs=0.003)


@pytest.mark.timeout(300)
def test_a_weak_motor_beside_blade_flapping_is_read_from_its_height_and_yaw(tmp_path):
    # Beside blade flapping the vehicle settles at the speed whose flapping moment cancels
    # the weak motor's: no gyro sees the motor's roll or pitch moment. With one coefficient
    # for the moment, the height and the yaw, that zero was the motor's and a payload took
    # the thrust deficit (multi-set flights 7, 28, 36). The rotor torque it lacks still
    # shows in the yaw, which a payload does not explain.
    effects = ["blade_flapping:k_f=1.8e-5", "motor_gain:motor=2,scale=0.95"]
    result = analyze(_hover_doublets(tmp_path, effects, seed=4), closed_loop=False)
    assert "mass" not in result.verdict
    found = {f.effect: f.parameters for f in result.findings}
    assert found["motor_gain"]["scale"] == pytest.approx(0.95, abs=0.01)
    assert found["motor_gain"]["motor"] in (2.0, 4.0)


@pytest.mark.timeout(300)
def test_a_weak_motor_whose_thrust_deficit_the_floor_balances_is_read_from_its_moments(tmp_path):
    # A ground effect adds about as much thrust at the hover height as a motor at 0.977
    # lacks: the full motor candidate predicted a height deficit the height does not show,
    # and a centre-of-mass offset, which explains the moment alone, was named instead
    # (multi-set flight 18). The moments and the yaw still read the motor. Read from its
    # level there, k took the motor's deficit and the held-out take-off and landing
    # blocks refused it; its change with height within a few seconds is the floor's alone.
    effects = ["ground_effect:k=1.7", "motor_gain:motor=1,scale=0.975"]
    result = analyze(_hover_doublets(tmp_path, effects, seed=7), closed_loop=False)
    assert "com_offset" not in result.verdict
    assert sorted(result.verdict) == ["ground_effect", "motor_gain"]
    found = {f.effect: f.parameters for f in result.findings}
    assert found["motor_gain"]["scale"] == pytest.approx(0.975, abs=0.01)
    assert found["ground_effect"]["k"] == pytest.approx(1.7, rel=0.15)


def test_a_ground_effect_whose_moments_read_nothing_is_not_refused_as_another_moment(tmp_path):
    # Beside blade flapping's free nuisance the moments column can read nothing at all: in
    # the joint refit of standard-set flight 15 the moments read -0.00 against k = 1.78 in
    # the height (true 1.80), and the lower bound of 0 on the ratio sent the ground effect
    # out. A reading within its errors of the range measures no other moment; one well
    # below it still does.
    path = _hover_doublets(tmp_path, ["ground_effect:k=1.5"], seed=4)
    basis = Basis(load_flight(path))
    stack = Stack(basis.channels)
    ground = next(c for c in library() if c.label == "ground_effect")
    fit = fit_candidate(stack, basis, ground, Base(stack, []))
    k, se = float(fit.beta[0]), fit.se
    assert 1.0 < k < 2.0
    assert ground.implausible(basis, fit.term.theta, fit.beta, se) == ""
    nothing = np.array([k, -se[1]])
    assert ground.implausible(basis, fit.term.theta, nothing, se) == ""
    other = np.array([k, -5.0 * se[1] - 0.1 * k])
    assert "another moment" in ground.implausible(basis, fit.term.theta, other, se)


@pytest.mark.timeout(300)
def test_a_payload_is_read_from_a_specific_force_z_accelerometer(tmp_path):
    # An accelerometer that reads specific force reads no tilt on x and y, so the firmware's
    # tilt, and the thrust's vertical part in the height with it, is off by a few percent:
    # the height's thrust level held a 100 g lighter vehicle at a robust Wald statistic
    # under 3 and the payload was missed (multi-set flight 33: 53 g). The z accelerometer
    # reads thrust over the true mass at any tilt.
    path = _hover_doublets(tmp_path, ["accel_specific_force", "mass:delta_kg=-0.1"], seed=2)
    basis = Basis(load_flight(path, NOMINAL), NOMINAL)
    reading = Mass("mass", "z accelerometer", ("delta_kg",), "az", accelerometer=True)
    assert set(reading.design(basis, None).linear[0]) == {"az"}
    result = analyze(path, closed_loop=False)
    (finding,) = [f for f in result.findings if f.effect == "mass"]
    assert finding.variant == "z accelerometer"
    assert finding.parameters["delta_kg"] == pytest.approx(-0.1, abs=0.015)


def test_a_gravity_reading_accelerometer_offers_no_payload_reading(tmp_path):
    # The z accelerometer of eq 4.13 reads gravity's component, whatever the mass: the
    # accelerometer's variant then has no column (the height's variant reads the payload).
    basis = Basis(load_flight(_hover_doublets(tmp_path, ["mass:delta_kg=0.05"], seed=8)), NOMINAL)
    reading = Mass("mass", "z accelerometer", ("delta_kg",), "az", accelerometer=True)
    assert reading.design(basis, None).linear == []
    assert set(Mass("mass").design(basis, None).linear[0]) == {"z"}
