"""The sensor and attitude candidates on short flights with several effects at once."""

from __future__ import annotations

import numpy as np
import pytest
from sim_support import doublet_hover, fly_pilot

from quadgs.analyzer.core import analyze
from quadgs.analyzer.fit import Stack
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import Basis
from quadgs.analyzer.scenarios import commands_for
from quadgs.analyzer.select import TESTED_PER_ROUND, forward_select
from quadgs.effects import parse_effects
from quadgs.effects.compass_bias import CompassBias
from quadgs.effects.gyro_bias_drift import GyroBiasDrift
from quadgs.simulator.batch import simulate

DURATION_S = 45.0
#: Set down facing away from north: the take-off turn gives the compass channels a span.
HEADING_DEG = 100.0


@pytest.fixture(scope="module")
def drift_flight(tmp_path_factory):
    """A drifting gyro (all three axes), a biased accelerometer and a dipping field, set down
    facing away from north."""
    path = tmp_path_factory.mktemp("drift") / "flight.csv"
    effects = [
        "gyro_bias_drift:x=0.2,y=-0.15,z=0.6",
        "accel_bias:x=0.12,y=-0.1,z=0.2",
        "mag_inclination:deg=45",
    ]
    commands = commands_for(doublet_hover, DURATION_S)
    simulate(
        commands, DURATION_S, seed=7, effects=parse_effects(effects), heading_deg=HEADING_DEG
    ).write_recording(path)
    return path


def test_a_drifting_yaw_gyro_is_read_from_the_compass_not_taken_for_soft_iron(drift_flight):
    # The gyro-integrated yaw runs ahead of the compass by the ramp's integral, a bend in
    # every heading segment: without its own column it was read as a soft-iron error. With
    # it, the drift's large gain at rest must not bar the field's dip from the compass.
    result = analyze(drift_flight, closed_loop=False)
    assert sorted(result.verdict) == ["accel_bias", "gyro_bias_drift", "mag_inclination"]
    drift = next(f for f in result.findings if f.effect == "gyro_bias_drift")
    assert drift.parameters["z"] == pytest.approx(0.6, rel=0.25)
    assert drift.parameters["x"] == pytest.approx(0.2, rel=0.25)


def test_fits_that_are_not_physical_leave_their_test_places_to_the_next(drift_flight):
    # Set down 100 deg from north, the heading at rest gains hugely as a compass offset,
    # which is refused as a vehicle set down facing that way. Six such fits ahead of the
    # gyro drift used to fill the round's six test places, and the search stopped there.
    basis = Basis(load_flight(drift_flight))
    stack = Stack(basis.channels)
    crowd = [
        CompassBias("compass_bias", f"copy {k}", ("deg",), "heading_rest", "heading")
        for k in range(TESTED_PER_ROUND)
    ]
    drift = GyroBiasDrift("gyro_bias_drift", "", ("x", "y", "z"), "rest_p", "time")
    selection = forward_select(stack, basis, [*crowd, drift])
    assert [s.term.cand.label for s in selection.rounds[0][:TESTED_PER_ROUND]] == [
        c.label for c in crowd
    ]
    assert [t.cand.effect for t in selection.terms] == ["gyro_bias_drift"]


def test_the_level_at_rest_is_not_whitened_away(drift_flight):
    # Landed, the gyros and accelerometers read their biases as a level. An AR(2) filter
    # fitted to that residual took the level for a unit root and kept a small fraction of
    # its chi-square (on a 150 s flight a 0.12 m/s^2 bias gained 25 instead of ~17000).
    basis = Basis(load_flight(drift_flight))
    stack = Stack(basis.channels)
    for name in ("rest_p", "rest_q", "rest_ax", "rest_ay", "rest_az"):
        ch = basis.channels[name]
        prep = stack.preps[name]
        level = np.full(ch.n, ch.y.mean())
        kept = float(np.sum(prep.apply(level) ** 2))
        assert kept == pytest.approx(ch.n * (ch.y.mean() / prep.sigma) ** 2, rel=0.1), name


def test_a_range_finder_reading_high_does_not_make_the_floor_look_like_flight(tmp_path):
    # With an offset of 4 cm the vehicle on its feet, motors spinning up, read 0.098 m and
    # counted as flying: the model's fall that the floor stops then swamped the height
    # channel (a chi-square of a million) and crowded the offset out of the tested six.
    def hover(t: float) -> tuple[float, float, float]:
        return (0.0, 0.0, 0.5) if 2.0 <= t < 14.0 else (0.0, 0.0, 0.0)

    take_off_s = []
    for k, spec in enumerate(("rangefinder_bias:s=1,b=0", "rangefinder_bias:s=1,b=0.04")):
        path = tmp_path / f"{k}.csv"
        simulate(
            commands_for(hover, 17.0), 17.0, seed=8, effects=parse_effects([spec])
        ).write_recording(path)
        flight = load_flight(path)
        take_off_s.append(float(flight.t_s[np.argmax(flight.airborne)]))
    assert take_off_s[1] == pytest.approx(take_off_s[0], abs=0.1)


def test_a_specific_force_accelerometer_is_not_named_drag_beside_other_effects(tmp_path):
    # The drag candidate's lag tau is a parameter the fit chooses; at tau = inf it is the
    # specific-force accelerometer. Beside blade flapping and an accelerometer bias a drag
    # at tau = 6.9 s gained 8 more than none and was named (c = 0.14) in its place.
    path = tmp_path / "flight.csv"
    effects = ["accel_specific_force", "blade_flapping:k_f=1.5e-05", "accel_bias:x=0.1,y=0.1,z=0"]
    simulate(
        commands_for(doublet_hover, 40.0), 40.0, seed=32, effects=parse_effects(effects)
    ).write_recording(path)
    verdict = analyze(path, closed_loop=False).verdict
    assert "accel_specific_force" in verdict
    assert "drag" not in verdict


def _doublets(tmp_path, effects: list[str]) -> tuple[Basis, Stack]:
    """The regressors and stacked system of a doublet hover flown with ``effects``."""
    path = tmp_path / "flight.csv"
    simulate(
        commands_for(doublet_hover, DURATION_S), DURATION_S, seed=7, effects=parse_effects(effects)
    ).write_recording(path)
    basis = Basis(load_flight(path))
    return basis, Stack(basis.channels)


@pytest.mark.parametrize("dip_deg", [0.0, 30.0])
def test_a_steady_pitch_is_not_read_as_a_dipping_field(tmp_path, dip_deg):
    # A weak motor pitches the vehicle by about 12 deg. The 2-axis compass in the frame's
    # plane reads even a level field's tilted projection, an error of about -phi theta,
    # which under that pitch is first order in the roll: left out of the nominal heading it
    # was accepted as a field dipping by -12 deg, and it pulled a true 30 deg dip to 16 deg.
    from quadgs.analyzer.select import IC_MIN, fit_candidate, test_candidate
    from quadgs.effects.mag_inclination import ANALYSIS

    effects = ["motor_gain:motor=1,scale=0.95"]
    if dip_deg:
        effects.append(f"mag_inclination:deg={dip_deg:g}")
    basis, stack = _doublets(tmp_path, effects)
    (dip,) = ANALYSIS.candidates()
    scored = test_candidate(stack, basis, fit_candidate(stack, basis, dip, []), [])
    found_deg = float(np.degrees(np.arctan(scored.beta[0])))
    if dip_deg:
        assert scored.accepted, scored.reason
        assert found_deg == pytest.approx(dip_deg, abs=3.0)
    else:
        assert scored.ic_gain < IC_MIN, (found_deg, scored.chi2_gain)


@pytest.mark.parametrize("specific_force", [False, True])
def test_a_specific_force_reading_must_show_on_z_as_well(tmp_path, specific_force):
    # Beside blade flapping and a drifting gyro the x and y accelerometer channels gain from
    # the specific-force offset at a factor near 1 (4 wrong names on the standard set); the
    # z channel, where a specific-force accelerometer reads thrust over mass, gives it a
    # factor near 0. Each part must show it.
    from quadgs.analyzer.registry import library
    from quadgs.analyzer.select import fit_candidate, test_candidate

    effects = ["blade_flapping:k_f=1.5e-05", "gyro_bias_drift:x=-0.3,y=0.3,z=-0.5"]
    if specific_force:
        effects.append("accel_specific_force")
    basis, stack = _doublets(tmp_path, effects)
    by_label = {c.label: c for c in library()}
    terms = []
    for label in ("gyro_bias_drift", "blade_flapping"):
        terms.append(fit_candidate(stack, basis, by_label[label], terms).term)
    scored = fit_candidate(stack, basis, by_label["accel_specific_force"], terms)
    scored = test_candidate(stack, basis, scored, terms)
    if specific_force:
        assert scored.accepted, scored.reason
    else:
        assert scored.reason.startswith("its az part needs a factor"), scored.reason


def test_a_small_range_offset_is_read_at_rest(tmp_path):
    # 10 mm high, the rest reading sits a few mm above the clipped floor value. Prewhitened,
    # the rest level looked like a unit root to the AR(2) filter, which kept a chi-square of
    # about 15 of thousands. (The noisy reading's clip lifts the mean: 13 mm is read.)
    from quadgs.analyzer.select import fit_candidate, test_candidate
    from quadgs.effects.rangefinder_bias import RangefinderOffset, _candidates

    path = tmp_path / "flight.csv"
    fly_pilot(path, doublet_hover, DURATION_S, seed=7, effects=["rangefinder_bias:b=0.010"])
    basis = Basis(load_flight(path))
    stack = Stack(basis.channels)
    (offset,) = [c for c in _candidates() if isinstance(c, RangefinderOffset)]
    scored = test_candidate(stack, basis, fit_candidate(stack, basis, offset, []), [])
    assert scored.accepted, scored.reason
    params, _ = offset.parameters(basis, None, scored.beta, scored.se, 0.0)
    assert params["b"] == pytest.approx(0.010, abs=0.004)


def _rewrite(src, dst, change) -> None:
    """Copy a recording, passing each data row through ``change(row, column)`` (``row`` a
    list of strings, ``column`` the index of a column's name)."""
    lines = src.read_text().splitlines()
    head = next(k for k, line in enumerate(lines) if not line.startswith("#"))
    names = lines[head].split(",")
    out = lines[: head + 1]
    for line in lines[head + 1 :]:
        row = line.split(",")
        change(row, names.index)
        out.append(",".join(row))
    dst.write_text("\n".join(out) + "\n")


def _landed_after(row, column, after_s: float) -> bool:
    """Whether a row is after ``after_s`` [s] with the motors off."""
    return float(row[column("t_ms")]) > 1000.0 * after_s and float(row[column("pwm1")]) == 0.0


def _lying_tilted(src, dst, after_s: float, tilt_deg: float) -> None:
    """Copy a recording with the accelerometers at rest after ``after_s`` turned by
    ``tilt_deg`` about the body's y axis, as a craft lying with one side on a step reads."""
    c, s = np.cos(np.radians(tilt_deg)), np.sin(np.radians(tilt_deg))

    def turn(row, column) -> None:
        if not _landed_after(row, column, after_s):
            return
        ax, az = column("ax"), column("az")
        x, z = float(row[ax]), float(row[az])
        row[ax], row[az] = f"{c * x - s * z:.2f}", f"{s * x + c * z:.2f}"

    _rewrite(src, dst, turn)


@pytest.mark.parametrize("tilt_deg", [30.0, 180.0])
def test_a_craft_lying_tilted_after_landing_reads_no_accelerometer_bias(tmp_path, tilt_deg):
    # A craft lying tilted reads gravity's horizontal part at rest, one sliding on the
    # floor its friction, one upside down -g. Standard-set flight 33 touched down at 44 m/s
    # and slid for 10 s, and its "rest" was reported as an accelerometer bias of -4.96 and
    # 3.47 m/s^2 (true 0.15, 0.18); single-set flights that flipped read a z bias of -19.6.
    def hover(t: float) -> tuple[float, float, float]:
        return (0.0, 0.0, 0.5) if 2.0 <= t < 14.0 else (0.0, 0.0, 0.0)

    level = tmp_path / "level.csv"
    simulate(commands_for(hover, 32.0), 32.0, seed=8).write_recording(level)
    tilted = tmp_path / "tilted.csv"
    _lying_tilted(level, tilted, after_s=18.0, tilt_deg=tilt_deg)
    assert "rest_ax" in Basis(load_flight(level)).channels
    assert "rest_ax" not in Basis(load_flight(tilted)).channels
    assert "accel_bias" not in analyze(tilted, closed_loop=False).verdict


def test_a_craft_sliding_after_landing_still_reads_its_z_bias(tmp_path):
    # A craft sliding on the floor reads friction on x and y but still its weight on z:
    # standard-set flight 33 slid for 10 s after touching down at 44 m/s (6 m/s^2 on x and
    # y), and its z bias of -0.48 m/s^2, seen nowhere else, was missed with the x and y rest.
    from quadgs.analyzer.select import fit_candidate, test_candidate
    from quadgs.effects.accel_bias import AccelBias

    def hover(t: float) -> tuple[float, float, float]:
        return (0.0, 0.0, 0.5) if 2.0 <= t < 14.0 else (0.0, 0.0, 0.0)

    level = tmp_path / "level.csv"
    fly_pilot(level, hover, 32.0, seed=8, effects=["accel_bias:x=0.15,y=0.18,z=-0.45"])

    def slide(row, column) -> None:
        if not _landed_after(row, column, 18.0):
            return
        ax, ay = column("ax"), column("ay")
        row[ax] = f"{float(row[ax]) - 5.4:.2f}"
        row[ay] = f"{float(row[ay]) + 6.4:.2f}"

    sliding = tmp_path / "sliding.csv"
    _rewrite(level, sliding, slide)

    basis = Basis(load_flight(sliding))
    assert "rest_az" in basis.channels
    assert "rest_ax" not in basis.channels and "rest_ay" not in basis.channels
    stack = Stack(basis.channels)
    bias = AccelBias("accel_bias", "", ("x", "y", "z"), "az", "time", "", "accel")
    scored = test_candidate(stack, basis, fit_candidate(stack, basis, bias, []), [])
    assert scored.accepted, scored.reason
    params, _ = bias.parameters(basis, None, scored.beta, scored.se, 0.0)
    assert set(params) == {"z"}
    assert params["z"] == pytest.approx(-0.45, abs=0.03)


def test_a_tilt_over_the_limit_that_the_vehicle_comes_back_from_is_no_crash(tmp_path):
    # An offset centre of mass or a weak motor holds the vehicle near 20 deg and a doublet
    # takes it over 30 for a moment (standard-set flights 30 and 39 at 14 and 38 s): the
    # whole rest of the flight and the landed rest were left out as a crash, and flight
    # 30's gyro drift and accelerometer bias, read at that rest, were missed.
    level = tmp_path / "level.csv"
    fly_pilot(
        level, doublet_hover, DURATION_S, seed=7, effects=["gyro_bias_drift:x=0.2,y=-0.15,z=0"]
    )

    def tip_over(row, column) -> None:
        if 12000.0 <= float(row[column("t_ms")]) < 12200.0:
            row[column("phi")] = "0.56"

    over = tmp_path / "over.csv"
    _rewrite(level, over, tip_over)

    channels = Basis(load_flight(over)).channels
    assert {"rest_p", "rest_q", "rest_az"} <= set(channels)
    t_z = channels["z"].t_s
    assert not np.any((t_z > 11.0) & (t_z < 15.2))
    assert np.any(t_z > 30.0)
