"""The calibrated twin and the report's evidence: a real analysis of a simulated payload
flight through the real command line, its findings flown back with ``--calibration``, the
closed-loop replay's height and attitude RMS, each finding's held-out evidence, and bad
analyses refused in one line with exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quadgs.analyzer import core
from quadgs.analyzer.evidence import finding_evidence
from quadgs.analyzer.registry import library
from quadgs.analyzer.scenarios import commands_for
from quadgs.cli import main
from quadgs.effects import parse_effects
from quadgs.groundstation.analyze_panel import load_image
from quadgs.protocol.recording import read_recording
from quadgs.simulator.calibration import (
    CalibrationError,
    calibration_effects,
    finding_effect,
    model_id,
)
from quadgs.simulator.commands import as_commands, write_commands
from quadgs.simulator.effects import build_model
from quadgs.simulator.params import NOMINAL
from tests.sim_support import PAYLOAD_HOVER_S, payload_hover

DURATION_S = PAYLOAD_HOVER_S
PAYLOAD_KG = 0.08


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    """A payload flight, its command script, and its analysis (JSON and report)."""
    d = tmp_path_factory.mktemp("calibration")
    write_commands(d / "cmds.csv", as_commands(commands_for(payload_hover, DURATION_S)))
    fly = ["simulate", "--commands", str(d / "cmds.csv"), "--duration", str(DURATION_S)]
    assert main([*fly, "--out", str(d / "rec.csv"), f"--effect=mass:delta_kg={PAYLOAD_KG}"]) == 0
    report = ["--json", str(d / "analysis.json"), "--report", str(d / "report")]
    assert main(["analyze", str(d / "rec.csv"), *report]) == 0
    return d, fly, json.loads((d / "analysis.json").read_text())


def _hover_pwm_us(path) -> float:
    rec = read_recording(path)
    t = rec.data["t_ms"] / 1000.0
    pwm = np.mean([rec.data[f"pwm{i}"] for i in range(1, 5)], axis=0)
    return float(np.mean(pwm[(t > 6.0) & (t < 13.0)]))


def test_the_calibrated_twin_flies_like_the_recorded_vehicle(analysed, tmp_path):
    d, fly, data = analysed
    assert data["verdict"] == ["mass"]
    assert data["firmware"] == "v2" and data["vehicle"] == "sim"
    assert data["model_id"] == model_id(NOMINAL)
    assert (
        main([*fly, "--out", str(tmp_path / "cal.csv"), "--calibration", str(d / "analysis.json")])
        == 0
    )
    assert main([*fly, "--out", str(tmp_path / "nom.csv")]) == 0
    effects = read_recording(tmp_path / "cal.csv").meta["effects"]
    assert effects.startswith("mass:delta_kg=")
    assert float(effects.split("=")[1].split(",")[0]) == pytest.approx(PAYLOAD_KG, rel=0.2)
    # The heavier twin needs the recorded vehicle's thrust; the nominal one does not.
    recorded = _hover_pwm_us(d / "rec.csv")
    nominal = abs(_hover_pwm_us(tmp_path / "nom.csv") - recorded)
    calibrated = abs(_hover_pwm_us(tmp_path / "cal.csv") - recorded)
    assert nominal > 5.0 and calibrated < 0.3 * nominal


def test_the_headline_replay_scores_height_and_attitude_and_each_finding_has_evidence(analysed):
    d, _, data = analysed
    replay = data["closed_loop"]
    for twin in ("nominal", "corrected"):
        scores = replay[twin]
        assert set(scores) >= {
            "height_rms_difference_m",
            "roll_rms_difference_deg",
            "pitch_rms_difference_deg",
        }
        assert all(np.isfinite(v) for v in scores.values())
    # The calibrated twin of the replay is the one --calibration flies.
    (finding,) = data["findings"]
    (flown,) = parse_effects(replay["effects"])
    calibrated = finding_effect(finding)
    assert flown.id == calibrated.id
    assert flown.parameters == pytest.approx(calibrated.parameters, rel=1e-5)
    names = data["report_files"]
    assert names[0] == "closed_loop.png" and "evidence1_mass_z.png" in names
    for name in ("closed_loop.png", "evidence1_mass_z.png"):
        assert load_image(d / "report" / name).std() > 10  # a plot, not a blank page
    # The evidence's numbers: on held-out time the payload finding removes most of the
    # height residual.
    flight = core.load_flight(d / "rec.csv")
    basis = core.Basis(flight, NOMINAL)
    stack = core.Stack(basis.channels)
    mass = [c for c in library() if c.effect == "mass"]
    selection = core.forward_select(stack, basis, mass, lambda n: None)
    (evidence,) = finding_evidence(stack, selection.terms, ["z"])
    before, after = evidence.rms()
    assert after < 0.5 * before


def _analysis(**changes):
    data = {
        "format": "quadrec-analysis/1",
        "recording": "flight.csv",
        "firmware": "v2",
        "vehicle": "sim",
        "model_id": model_id(NOMINAL),
        "findings": [{"effect": "mass", "parameters": {"delta_kg": 0.05}}],
    }
    data.update(changes)
    return data


@pytest.mark.parametrize(
    ("analysis", "firmware", "message"),
    [
        ([1, 2], "v2", "not an analysis (format 'list'"),
        (_analysis(format="quadrec/1"), "v2", "format 'quadrec/1', expected 'quadrec-analysis/1'"),
        (_analysis(firmware=""), "v2", "does not say which firmware"),
        (
            _analysis(firmware="thesis"),
            "v2",
            "made on a thesis recording; it cannot calibrate a v2",
        ),
        (_analysis(), "thesis", "made on a v2 recording; it cannot calibrate a thesis twin"),
        (_analysis(model_id="0123"), "v2", "made against another nominal vehicle (model 0123"),
        (
            _analysis(findings=[{"effect": "warp", "parameters": {}}]),
            "v2",
            "finding 1: effect 'warp' is not one this simulator can inject",
        ),
        (
            _analysis(findings=[{"effect": "mass", "parameters": {"grams": 3}}]),
            "v2",
            "finding 1: effect 'mass' has no parameter 'grams'",
        ),
        (_analysis(findings="mass"), "v2", "'findings' must be a list"),
    ],
)
def test_an_analysis_that_cannot_calibrate_this_twin_is_refused(analysis, firmware, message):
    with pytest.raises(CalibrationError) as error:
        calibration_effects(analysis, firmware, source="a.json")
    assert str(error.value).startswith("a.json: ") and message in str(error.value)


def test_the_avr_twin_takes_a_v2_analysis_and_unfitted_parameters_are_neutral():
    assert (
        calibration_effects(_analysis(), "avr").effects[0].spec().startswith("mass:delta_kg=0.05")
    )
    # An inertia finding of iz alone leaves ix and iy nominal (the effect's default scales
    # them by 1.2); a gyro scale of z alone leaves x and y at 1.
    for finding, index in (
        ({"effect": "inertia", "parameters": {"iz": 0.02}}, "iz"),
        ({"effect": "gyro_scale", "parameters": {"z": 1.1}}, "z"),
        ({"effect": "battery_sag", "parameters": {"per_charge": 1e-4}}, "per_charge"),
    ):
        changed = build_model([finding_effect(finding)]) != build_model([])
        assert changed.sum() == 1, (finding, index)


def test_the_command_line_refuses_a_bad_calibration_in_one_line(analysed, tmp_path, capsys):
    _, fly, data = analysed
    other = tmp_path / "thesis.json"
    other.write_text(json.dumps({**data, "firmware": "thesis"}))
    not_json = tmp_path / "notes.txt"
    not_json.write_text("no json here\n")
    cases = [
        ([*fly, "--out", str(tmp_path / "x.csv"), "--calibration", str(other)], "made on a thesis"),
        ([*fly, "--out", str(tmp_path / "x.csv"), "--calibration", str(not_json)], "not JSON"),
        (["vehicle", "--calibration", str(other)], "cannot calibrate a v2 twin"),
        (["--zenoh", "tcp/127.0.0.1:1", "--calibration", str(other)], "built-in simulated"),
    ]
    for argv, message in cases:
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x.csv").exists()
