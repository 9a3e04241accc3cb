"""Ties resolved by experiment: a flight that cannot tell two effects apart says so and writes
the separating command script; a vehicle with either effect flying that script is named right."""

from __future__ import annotations

import json
import re

import pytest
from sim_support import attitude_doublets_35s

from quadgs.analyzer.core import analyze
from quadgs.analyzer.experiments import north_set_down
from quadgs.analyzer.registry import tie_between
from quadgs.analyzer.scenarios import commands_for
from quadgs.effects import parse_effects
from quadgs.groundstation.analyze_panel import ties_markdown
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
    exp, north = finding.experiments
    # Read on an assumed north set-down: the finding says the set-down heading reads the same.
    assert north["separates"] == ["compass_bias", "the set-down heading"]
    assert north["set_down_heading_deg"] == 0.0
    assert "cannot tell it from the set-down heading" in finding.explanation
    (tie,) = [t for t in result.ties if t["effects"][0] == "compass_bias"]
    assert tie["finding"] == "compass_bias"
    assert tie["script"] == north["script"]
    assert (report / str(north["script"])).exists()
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


def _rest_reading_deg(reason: str) -> float:
    found = re.search(r"the compass reads (-?\d+) deg at rest", reason)
    assert found is not None, reason
    return float(found.group(1))


@pytest.mark.timeout(900)
def test_a_start_away_from_north_ties_the_compass_offset_with_the_set_down_heading(tmp_path):
    # Set down at 60 deg with a 6 deg offset, undeclared: the compass reads 66 deg at rest,
    # a vehicle set down there with a true compass or at 60 deg with the offset. No finding
    # can read it (beyond 30 deg an offset is refused); the result's ties say so.
    spec = ["compass_bias:deg=6"]
    path = _fly(tmp_path, commands_for(_hover, 43.0), 43.0, spec, 22, heading_deg=60.0)
    report = tmp_path / "report"
    result = analyze(path, report_dir=report, closed_loop=False)
    assert "compass_bias" not in result.verdict
    (tie,) = [t for t in result.ties if t["effects"][0] == "compass_bias"]
    assert tie["effects"] == ["compass_bias", "the set-down heading"]
    assert tie["finding"] is None
    assert _rest_reading_deg(str(tie["reason"])) == pytest.approx(66.0, abs=1.0)
    assert "Not measured by this flight: compass_bias, tied with the set-down heading" in (
        result.summary()
    )
    script = report / str(tie["script"])
    assert script.name in result.report_files
    assert "--set-down-heading 0" in script.read_text()
    result.write_json(tmp_path / "analysis.json")
    saved = json.loads((tmp_path / "analysis.json").read_text())
    assert [t["script"] for t in saved["ties"] if t["effects"][0] == "compass_bias"] == [
        script.name
    ]
    # The dashboard's Analyze tab lists it from that JSON.
    tab = ties_markdown(saved["ties"])
    assert "- compass_bias, tied with the set-down heading: the compass reads" in tab
    assert f"Experiment: `{script.name}`" in tab
    # Declared, the same flight reads the offset, and the tie is gone.
    declared = analyze(path, closed_loop=False, set_down_heading_deg=60.0)
    (offset,) = [f for f in declared.findings if f.effect == "compass_bias"]
    assert offset.parameters["deg"] == pytest.approx(6.0, abs=1.0)
    assert not [t for t in declared.ties if t["effects"][0] == "compass_bias"]
    # The written experiment, flown with the same offset from a north set-down, reads it.
    heading = tie["set_down_heading_deg"]
    assert heading == 0.0
    duration_s = north_set_down().duration_s
    flown = _fly(tmp_path, read_commands(script), duration_s, spec, 23, 0.0, "north.csv")
    again = analyze(flown, closed_loop=False, set_down_heading_deg=heading)
    (offset,) = [f for f in again.findings if f.effect == "compass_bias"]
    assert offset.parameters["deg"] == pytest.approx(6.0, abs=1.0)
    assert not [t for t in again.ties if t["effects"][0] == "compass_bias"]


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


def _steps(t: float) -> tuple[float, float, float]:
    if t < 2.0 or t >= 40.0:
        return 0.0, 0.0, 0.0
    return 0.0, 0.0, (0.25, 0.5)[int((t - 2.0) // 2.0) % 2]


@pytest.mark.timeout(900)
def test_a_flight_that_reads_the_scale_to_under_six_standard_errors_says_so(tmp_path):
    # Steps every 2 s read the scale to +-0.0096: a 5 % error stands 5.2 standard errors
    # clear of none, short of the information criterion's 6 (chi-square 25 + ln n), and is
    # named by nothing; the flight says it cannot read it (standard-set flight 31, +-0.0091).
    path = _fly(tmp_path, commands_for(_steps, 43.0), 43.0, ["rangefinder_bias:s=0.95,b=0"], 7)
    result = analyze(path, closed_loop=False)
    assert "rangefinder_bias" not in result.verdict
    (tie,) = [t for t in result.ties if t["effects"][0] == "rangefinder_bias (scale)"]
    found = re.search(r"scale only to \+-(0\.\d+)", str(tie["reason"]))
    assert found is not None and 0.0083 < float(found.group(1)) < 0.01


@pytest.mark.timeout(1800)
def test_range_steps_tell_the_range_finders_scale_from_its_offset(tmp_path):
    # A hover cannot read the scale: a scale alone is named by nothing, and the result says
    # the flight did not measure it, with the height sweep that would.
    spec = ["rangefinder_bias:s=1.08,b=0"]
    scaled = _fly(tmp_path, commands_for(_hover, 43.0), 43.0, spec, 6, name="scaled.csv")
    report = tmp_path / "scaled"
    result = analyze(scaled, report_dir=report, closed_loop=False)
    assert "rangefinder_bias" not in result.verdict
    (tie,) = [t for t in result.ties if t["effects"][0] == "rangefinder_bias (scale)"]
    assert tie["finding"] is None and tie["name"] == "range_steps"
    assert "read the range finder's scale only to +-0.0" in str(tie["reason"])
    assert "Not measured by this flight: rangefinder_bias (scale)" in result.summary()
    sweep = (report / str(tie["script"])).read_text()
    # Its offset reading high at rest is tied with a scale, and the finding says it.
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
    # One sweep for both, which the finding's tie names; flown with s = 1.08 below.
    (tie,) = [t for t in result.ties if t["effects"][0] == "rangefinder_bias (scale)"]
    assert tie["finding"] == "rangefinder_bias (offset)" and tie["script"] == script.name
    assert script.read_text() == sweep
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


def test_a_north_start_names_one_rate_scale_for_a_gyro_scale_and_an_inertia(tmp_path):
    # Set down facing north there is no take-off turn, and the accelerometers read the tilt
    # too noisily to split the rates' product s I_nominal / I: beside the inertia the gyro
    # scale's share reads -0.08 and -0.02 +- 0.10 for a true +0.074 (docs/analyzer.md,
    # "What stays unread"). The flight names one rate scale, at the product, with the other
    # as its tie and the east-start doublets that separate them.
    commands = commands_for(attitude_doublets_35s, 35.0)
    effects = ["gyro_scale:x=1.08,y=1.08,z=1.08", "inertia:scale=1.15"]
    path = _fly(tmp_path, commands, 35.0, effects, 40, name="north.csv")
    result = analyze(path, report_dir=tmp_path / "report", closed_loop=False)
    scales = [f for f in result.findings if f.effect in ("gyro_scale", "inertia")]
    assert len(scales) == 1, result.verdict
    (scale,) = scales
    other = {"gyro_scale": "inertia", "inertia": "gyro_scale"}[scale.effect]
    assert other in scale.indistinguishable_from
    assert [e["separates"] for e in scale.experiments] == [sorted([scale.effect, other])]
    assert "facing 90 deg" in str(scale.experiments[0]["reason"])
