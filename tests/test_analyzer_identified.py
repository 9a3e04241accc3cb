"""Vehicles that are not the thesis vehicle: the model identified from the log, and the effects
found against it, on generic simulated multirotors written as research-stack logs and on the
shared hardware logs."""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import numpy as np
import pytest
from reallogs_support import needs_reallogs, reallog

from quadgs.analyzer.core import analyze
from quadgs.cli import main
from quadgs.importers.multirotor_ulog import ulog_bytes
from quadgs.simulator.multirotor import (
    Leg,
    MultirotorEffects,
    random_airframe,
    random_plan,
    simulate_multirotor,
)
from quadgs.simulator.multirotor_log import bracket_lines

PX4 = "px4/esc_status_log.ulg"
ACSL_0613 = "acsl/log_20240613_115633.log.gz"
ACSL_0621 = "acsl/log_20240621_103807.log.gz"


def _fly(path, n_motors, effects, seed, aggressive=False, low_hover=False):
    rng = np.random.default_rng(seed)
    params = random_airframe(rng, n_motors)
    flight = simulate_multirotor(params, random_plan(rng, aggressive, low_hover), effects, seed)
    path.write_text("".join(bracket_lines(flight)))
    return flight, params


def test_a_concealed_weak_motor_is_named_in_the_logs_numbering(tmp_path):
    log = tmp_path / "hexa.log"
    _fly(log, 6, MultirotorEffects(weak_motor=4, weak_loss=0.3), seed=5)
    result = analyze(log, report_dir=tmp_path / "report")
    weak = [f for f in result.findings if f.effect == "weak_motor"]
    assert len(weak) == 1, result.summary()
    assert weak[0].parameters["motor"] == 4
    assert weak[0].parameters["loss"] == pytest.approx(0.3, abs=0.06)
    assert "motor 4" in result.summary()
    assert result.verdict == ["weak_motor"]
    # The thesis twin's path: the selection's candidate table (one weak-motor candidate per
    # motor of the log, each with its test result), the residual windows and the held-out
    # evidence figure of the finding.
    tested = {c["candidate"]: c["result"] for c in result.candidates}
    assert {f"weak_motor (motor {j})" for j in range(1, 7)} <= set(tested)
    assert tested["weak_motor (motor 4)"] == "accepted"
    files = set(result.report_files)
    assert {"flight.png", "residual_vs_time.png", "evidence1_weak_motor_moment_roll.png"} <= files
    assert all((tmp_path / "report" / f).stat().st_size > 10_000 for f in files)
    # Its title is read whole: no ink at the image's left or right edge in the title band
    # (on one line it ran off both sides of the one-panel figure).
    image = plt.imread(tmp_path / "report" / "evidence1_weak_motor_moment_roll.png")
    band = image[: image.shape[0] // 8, :, :3].mean(axis=2)
    assert (band < 0.5).any() and not (band[:, :3] < 0.5).any() and not (band[:, -3:] < 0.5).any()
    assert weak[0].fit_after["moment_roll"] < 0.2 * weak[0].fit_before["moment_roll"]


def test_an_aggressive_healthy_flight_is_not_a_motor_fault(tmp_path):
    log = tmp_path / "quad.log"
    flight, _ = _fly(log, 4, MultirotorEffects(), seed=0, aggressive=True)
    # The flight is hard enough that a motor working above its share over a short stretch
    # would be mistaken for a weak one: tilts past 40 deg, one motor at over 1.3x the mean
    # for whole seconds.
    c = flight.columns
    assert np.degrees(np.arccos(1 - 2 * (c["q1"] ** 2 + c["q2"] ** 2))).max() > 40.0
    u = flight.motor_command
    on = u.mean(axis=1) > 0.15
    share = u[on] / u[on].mean(axis=1, keepdims=True)
    assert (share.max(axis=1) > 1.3).sum() > 100
    result = analyze(log)
    assert result.findings == [], result.summary()
    assert "Verdict: nothing significant is missing from the identified model." in (
        result.summary()
    )


def test_a_mass_change_against_the_reference_flight(tmp_path, capsys):
    rng = np.random.default_rng(11)
    params = random_airframe(rng, 8)
    ref = simulate_multirotor(params, random_plan(rng, False, False), MultirotorEffects(), 1)
    heavy = simulate_multirotor(
        params, random_plan(rng, False, False), MultirotorEffects(mass_scale=1.2), 2
    )
    (tmp_path / "ref.log").write_text("".join(bracket_lines(ref)))
    (tmp_path / "heavy.log").write_text("".join(bracket_lines(heavy)))
    alone = analyze(tmp_path / "heavy.log")
    assert "mass_change" not in alone.verdict
    assert any("--reference" in n for n in alone.notes)
    out = tmp_path / "a.json"
    args = ["analyze", str(tmp_path / "heavy.log"), "--reference", str(tmp_path / "ref.log")]
    assert main([*args, "--json", str(out)]) == 0
    assert "heavier" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["format"] == "quadrec-analysis/1"
    mass = next(f for f in data["findings"] if f["effect"] == "mass_change")
    assert mass["parameters"]["mass_change"] == pytest.approx(0.2, abs=0.02)


@needs_reallogs
def test_the_px4_logs_unequally_loaded_motors_are_seen_but_not_called_a_fault():
    # The shared README: ESC rpm [2247, 2388, 2386, 2518] and current [5.2, 6.3, 6.6, 8.0] A
    # while airborne: motor 4 works hardest, motor 1 least.
    result = analyze(reallog(PX4))
    shares = result.diagnostics["identified"]["motors"]["command_share"]
    assert int(np.argmax(shares)) == 3 and int(np.argmin(shares)) == 0
    assert result.findings == []
    assert result.nominal.motor_count == 4
    assert result.nominal.hover_command == pytest.approx(0.54, abs=0.03)
    # Not one weak motor but the two spin directions loaded apart: the commands squared and
    # the ESCs' own speeds squared agree on about 10 % (a yaw trim).
    balance = next(n for n in result.notes if n.startswith("From the motors' shares"))
    assert "the counter-clockwise rotors make 10.6 % less thrust" in balance
    assert "(the ESCs' speeds squared say 10.5 % less)" in balance and "a yaw trim" in balance
    escs = next(n for n in result.notes if n.startswith("The ESCs measured"))
    # Over the located flight's airborne time (its README, from the whole log while airborne:
    # 2247, 2388, 2386, 2518).
    assert "speed [2247, 2385, 2388, 2519] rpm (motor 4 +5.6 % over the mean)" in escs


@needs_reallogs
def test_the_x8_against_its_other_flight_and_its_stacks_thrust_model():
    result = analyze(reallog(ACSL_0613), reference=reallog(ACSL_0621))
    mass = next(f for f in result.findings if f.effect == "mass_change")
    # The same lift took about 1.2x the command on 13 June (U1 26.30 N against 23.09 N).
    assert mass.parameters["mass_change"] == pytest.approx(0.215, abs=0.03)
    assert "battery_sag" in mass.indistinguishable_from
    note = next(n for n in result.notes if "thrust command is" in n)
    ratio = float(note.split("thrust command is ")[1].split(" times")[0])
    # U1 = 26.3 N hover for m g = 18.8 N.
    assert ratio == pytest.approx(1.4, abs=0.06)
    assert any("weak-motor test is not run" in w for w in result.read_warnings)
    # It has body rates: what it lacks for the attitude response is said, not guessed at.
    assert "attitude response not identified (the motor positions are unknown)" in result.notes[0]


def test_a_motor_that_fails_mid_flight_is_located_in_time(tmp_path):
    log = tmp_path / "quad.log"
    _fly(log, 4, MultirotorEffects(weak_motor=3, weak_loss=0.45, weak_from_s=30.0), seed=4)
    result = analyze(log)
    weak = next(f for f in result.findings if f.effect == "weak_motor")
    assert weak.parameters["motor"] == 3
    # Located to the 2 s block where the moment balance steps; the loss is the one after it.
    assert weak.parameters["_onset_s"] == pytest.approx(30.0, abs=3.0)
    assert weak.parameters["loss"] == pytest.approx(0.45, abs=0.06)
    # The thrust it no longer makes is the motor's, not the battery's.
    assert "battery_sag" not in result.verdict


def test_a_ulog_with_its_own_motor_numbering_names_the_motor_by_it(tmp_path):
    # A short flight, its motors numbered in reverse in the log (commands and the CA_ROTOR
    # parameters alike): the finding names the log's number, and the geometry is the log's
    # own, not PX4's default numbering assumed.
    params = random_airframe(np.random.default_rng(3), 4)
    plan = [
        Leg((0.0, 0.0, 0.0), 1.5),
        Leg((0.0, 0.0, -2.0), 3.0),
        Leg((4.0, 0.0, -2.0), 6.0),
        Leg((4.0, 0.0, 0.05), 4.0),
        Leg((4.0, 0.0, 0.05), 1.0),
    ]
    flight = simulate_multirotor(params, plan, MultirotorEffects(weak_motor=2, weak_loss=0.3), 3)
    log = tmp_path / "reversed.ulg"
    log.write_bytes(ulog_bytes(flight, motor_order=[3, 2, 1, 0]))
    result = analyze(log)
    weak = next(f for f in result.findings if f.effect == "weak_motor")
    assert weak.parameters["motor"] == 3  # the simulation's motor 2 is the log's motor 3
    assert weak.parameters["loss"] == pytest.approx(0.3, abs=0.06)
    assert not any("assumed" in w for w in result.read_warnings)
