"""Ties resolved by experiment: a flight that cannot tell two effects apart says so and writes
the separating command script; a vehicle with either effect flying that script is named right."""

from __future__ import annotations

import json

import pytest

from quadgs.analyzer.core import analyze
from quadgs.analyzer.registry import tie_between
from quadgs.analyzer.scenarios import commands_for
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate
from quadgs.simulator.commands import read_commands


def _fly(tmp_path, commands, duration_s, effects, seed, heading_deg=0.0, name="flight.csv"):
    path = tmp_path / name
    simulate(
        commands, duration_s, seed=seed, effects=parse_effects(effects), heading_deg=heading_deg
    ).write_recording(path)
    return path


def _hover(t: float) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0) if t < 2.0 or t >= 40.0 else (0.0, 0.0, 0.5)


@pytest.mark.timeout(900)
def test_a_north_start_ties_compass_bias_with_soft_iron_and_writes_the_turn(tmp_path):
    path = _fly(tmp_path, commands_for(_hover, 43.0), 43.0, ["compass_bias:deg=6"], seed=21)
    report = tmp_path / "report"
    result = analyze(path, report_dir=report, closed_loop=False)
    finding = next(f for f in result.findings if f.effect == "compass_bias")
    assert "compass_soft_iron" in finding.indistinguishable_from
    (exp,) = finding.experiments
    assert exp["separates"] == ["compass_bias", "compass_soft_iron"]
    assert exp["set_down_heading_deg"] == 90.0
    script = report / str(exp["script"])
    assert script.name in result.report_files
    commands = read_commands(script)
    assert commands[-1].t_s > 40.0
    assert "set the vehicle down facing 90 deg" in script.read_text().lower()
    assert "--set-down-heading 90" in script.read_text()
    result.write_json(tmp_path / "analysis.json")
    saved = json.loads((tmp_path / "analysis.json").read_text())
    names = [e["script"] for f in saved["findings"] for e in f["experiments"]]
    assert script.name in names


@pytest.mark.parametrize(
    ("a", "b", "effect_a", "effect_b"),
    [
        ("latency", "motor_lag", "latency:s=0.01", "motor_lag:tau=0.26"),
        # Set down facing 90 deg: the compass's take-off turn against the gyro's yaw.
        ("gyro_scale", "inertia", "gyro_scale:x=1.08,y=1.08,z=1.08", "inertia:scale=1.1"),
        ("motor_gain", "com_offset", "motor_gain:motor=4,scale=0.96", "com_offset:x=0.01,y=0"),
        (
            "compass_bias",
            "compass_soft_iron",
            "compass_bias:deg=6",
            "compass_soft_iron:a=6,b=2,c=0,d=0",
        ),
    ],
)
@pytest.mark.timeout(1800)
def test_the_separating_experiment_names_the_right_effect(tmp_path, a, b, effect_a, effect_b):
    tie = tie_between(a, b)
    assert tie is not None
    exp = tie.experiment()
    script = exp.write(tmp_path / "CMDS.csv")
    commands = read_commands(script)
    # The pilot sets the vehicle down as the script says and tells the analysis so.
    heading = exp.set_down_heading_deg
    for k, (present, absent, spec) in enumerate(((a, b, effect_a), (b, a, effect_b))):
        path = _fly(tmp_path, commands, exp.duration_s, [spec], 40 + k, heading or 0.0, f"{k}.csv")
        verdict = analyze(path, closed_loop=False, set_down_heading_deg=heading).verdict
        assert present in verdict, (spec, verdict)
        assert absent not in verdict, (spec, verdict)


@pytest.mark.timeout(1800)
def test_range_steps_tell_the_range_finders_scale_from_its_offset(tmp_path):
    # A hover cannot read the scale: its offset reading high at rest is tied with a scale.
    hover = _fly(tmp_path, commands_for(_hover, 43.0), 43.0, ["rangefinder_bias:s=1,b=0.03"], 5)
    report = tmp_path / "report"
    result = analyze(hover, report_dir=report, closed_loop=False)
    (finding,) = [f for f in result.findings if f.effect == "rangefinder_bias"]
    assert finding.variant == "offset"
    assert finding.indistinguishable_from == ["rangefinder_bias (scale)"]
    (exp,) = finding.experiments
    assert exp["separates"] == ["rangefinder_bias (offset)", "rangefinder_bias (scale)"]
    script = report / str(exp["script"])
    assert script.name == "experiment_rangefinder_bias_offset_vs_rangefinder_bias_scale.csv"
    # The vehicle with either effect flies that script and is named right, without the tie.
    tie = tie_between("rangefinder_bias", "rangefinder_bias")
    assert tie is not None
    duration_s = tie.experiment().duration_s
    commands = read_commands(script)
    for k, (spec, variant, name, value, tol) in enumerate(
        (
            ("rangefinder_bias:s=1.08,b=0", "scale", "s", 1.08, 0.025),
            ("rangefinder_bias:s=1,b=0.03", "offset", "b", 0.03, 0.005),
        )
    ):
        path = _fly(tmp_path, commands, duration_s, [spec], 60 + k, name=f"{k}.csv")
        result = analyze(path, closed_loop=False)
        found = [f for f in result.findings if f.effect == "rangefinder_bias"]
        assert [f.variant for f in found] == [variant], (spec, result.verdict)
        assert found[0].parameters[name] == pytest.approx(value, abs=tol), spec
        assert found[0].indistinguishable_from == [], spec
