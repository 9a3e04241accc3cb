"""The analyzer on seeded simulator flights: no effect -> verdict [], clear effects named."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quadgs.analyzer.core import analyze
from quadgs.analyzer.fit import level_innovations
from quadgs.analyzer.flight import load_flight
from quadgs.analyzer.model import Basis, Channel
from quadgs.analyzer.registry import library
from quadgs.analyzer.scenarios import commands_for
from quadgs.cli import main
from quadgs.effects import parse_effects
from quadgs.effects.mass import Mass
from quadgs.simulator.batch import simulate

DURATION_S = 45.0


def _schedule(t: float) -> tuple[float, float, float]:
    if t < 2.0 or t >= 42.0:
        return 0.0, 0.0, 0.0
    if 20.0 <= t < 22.0:
        return 0.1, 0.0, 0.45
    return 0.0, 0.0, 0.3 if t < 20.0 else 0.5


@pytest.fixture(scope="module")
def commands():
    return commands_for(_schedule, DURATION_S)


def _flight(tmp_path, commands, effects, seed):
    path = tmp_path / "flight.csv"
    simulate(
        commands, DURATION_S, seed=seed, effects=parse_effects(effects), truth=True
    ).write_recording(path)
    return path


def test_no_effect_gives_an_empty_verdict(tmp_path, commands):
    result = analyze(_flight(tmp_path, commands, [], seed=11), closed_loop=False)
    assert result.verdict == []
    assert result.findings == []
    assert result.to_json()["format"] == "quadrec-analysis/1"


@pytest.mark.parametrize(
    ("effect", "expected", "name", "true_value"),
    [
        ("battery_sag:rate_per_s=0.0008", "battery_sag", None, None),
        ("motor_gain:motor=3,scale=0.94", "motor_gain", "scale", 0.94),
        ("mass:delta_kg=0.08", "mass", "delta_kg", 0.08),
        # Yaw is excited only by sensor noise through the controller (no yaw command):
        # found by instrumental variables, so least squares' closed-loop bias cannot fake it.
        ("yaw_torque:k=0.04", "yaw_torque", "k", 0.04),
        # A range finder reading 3 cm high: at rest it lifts the reading off the clip.
        ("rangefinder_bias:s=1,b=0.03", "rangefinder_bias", "b", 0.03),
        # drag with its specific-force accelerometer: the x/y reading lags the gyros' tilt
        ("drag:c=0.4", "drag", "c", 0.4),
        # the roll step at 20 s gains the vehicle about 2 m/s, against which the discs tilt
        ("blade_flapping:k_f=2e-5", "blade_flapping", "k_f", 2e-5),
        # after landing the roll and pitch gyros read the bias gathered in flight
        ("gyro_bias_drift:x=0.2,y=0.2,z=0", "gyro_bias_drift", "x", 0.2),
    ],
)
def test_a_clear_effect_is_named_and_fitted(tmp_path, commands, effect, expected, name, true_value):
    result = analyze(_flight(tmp_path, commands, [effect], seed=5), closed_loop=False)
    assert result.verdict[:1] == [expected]
    finding = result.findings[0]
    if name is not None:
        assert finding.parameters[name] == pytest.approx(true_value, rel=0.2)
    else:
        # battery sag by time or by charge: both name the same slope near hover
        value = next(v for k, v in finding.parameters.items() if not k.startswith("_"))
        assert value == pytest.approx(0.0008, rel=0.25)
    lead = finding.channel
    assert finding.fit_after[lead] < finding.fit_before[lead]


def test_cli_writes_json_report_and_summary(tmp_path, commands, capsys):
    rec = _flight(tmp_path, commands, ["mass:delta_kg=0.08"], seed=2)
    out = tmp_path / "out.json"
    report = tmp_path / "report"
    code = main(["analyze", str(rec), "--json", str(out), "--report", str(report)])
    assert code == 0
    data = json.loads(out.read_text())
    assert data["verdict"] == ["mass"]
    assert data["recording"] == "flight.csv"
    finding = data["findings"][0]
    assert set(finding) >= {"effect", "parameters", "uncertainty", "explanation"}
    assert finding["fit_after"]["z"] < finding["fit_before"]["z"]
    pngs = sorted(p.name for p in report.glob("*.png"))
    assert "residual_vs_time.png" in pngs and "closed_loop.png" in pngs
    assert any(p.startswith("finding1_mass") for p in pngs)
    assert "mass" in capsys.readouterr().out


def test_truth_columns_and_metadata_are_never_read(tmp_path, commands):
    """Scrambling the true_ columns and the comment lines changes nothing."""
    path = _flight(tmp_path, commands, ["mass:delta_kg=0.08"], seed=7)
    first = analyze(path, closed_loop=False).to_json()
    lines = path.read_text().splitlines(keepends=True)
    header = next(i for i, s in enumerate(lines) if not s.startswith("#"))
    names = lines[header].strip().split(",")
    truth = [i for i, n in enumerate(names) if n.startswith("true_")]
    assert truth
    out = ["# format: quadrec/1\n", "# effects: ground_effect:k=3 latency:s=0.05\n"]
    out.append(lines[header])
    for k, row in enumerate(lines[header + 1 :]):
        cells = row.rstrip("\n").split(",")
        for i in truth:
            cells[i] = str((k * 7919 % 1000) / 100.0)
        out.append(",".join(cells) + "\n")
    path.write_text("".join(out))
    second = analyze(path, closed_loop=False).to_json()
    assert second["verdict"] == first["verdict"] == ["mass"]
    assert second["findings"][0]["parameters"] == first["findings"][0]["parameters"]


def test_compass_bias_is_read_from_a_start_facing_north(tmp_path, commands):
    path = _flight(tmp_path, commands, ["compass_bias:deg=8"], seed=5)
    result = analyze(path, closed_loop=False)
    assert result.verdict == ["compass_bias"]
    finding = result.findings[0]
    assert finding.parameters["deg"] == pytest.approx(8.0, rel=0.2)
    assert "facing north" in finding.explanation
    # From north the heading hardly changes: a heading-dependent error is not looked for.
    basis = Basis(load_flight(path))
    soft_iron = next(c for c in library() if c.effect == "compass_soft_iron")
    assert "needs a yaw turn" in soft_iron.implausible(basis, None, np.zeros(1), np.ones(1))


def test_soft_iron_is_seen_in_the_take_off_turn_from_a_start_facing_away(tmp_path, commands):
    path = tmp_path / "flight.csv"
    simulate(
        commands,
        DURATION_S,
        seed=4,
        effects=parse_effects(["compass_soft_iron:a=10,c=0"]),
        heading_deg=-120.0,
    ).write_recording(path)
    result = analyze(path, closed_loop=False)
    # The rest heading, 120 deg from north, is a start facing away, not a compass offset.
    assert result.verdict == ["compass_soft_iron"]
    finding = result.findings[0]
    assert finding.fit_after["heading_turn"] < finding.fit_before["heading_turn"]


def test_the_level_filter_whitens_a_random_walk_under_white_noise():
    # The x/y accelerometer channels' nuisance: a random-walk level (the gyro integral's
    # drift) under white noise. Its innovations must come out white with unit variance, or
    # the stack's chi-square gains would not be log-likelihood ratios.
    rng = np.random.default_rng(3)
    n, ratio, sigma = 6000, 3e-5, 2.2
    level = np.cumsum(rng.normal(0.0, sigma * np.sqrt(ratio), n)) + 1.5
    y = level + rng.normal(0.0, sigma, n)
    seg = np.zeros(n, dtype=np.int64)
    ch = Channel("ax", "m/s^2", np.arange(n), np.arange(n) * 0.02, y, np.ones(n), seg, 0)
    ch.level_ratio = ratio
    nu = level_innovations(ch, y)[500:] / sigma
    assert np.std(nu) == pytest.approx(1.0, abs=0.05)
    lag1 = np.dot(nu[1:], nu[:-1]) / np.dot(nu, nu)
    assert abs(lag1) < 0.05


def test_a_finding_on_a_rest_channel_gets_its_plot(tmp_path, commands):
    # The rest readings have no 1 s windows: the report draws the channel against time.
    rec = _flight(tmp_path, commands, ["rangefinder_bias:s=1,b=0.03"], seed=3)
    report = tmp_path / "report"
    result = analyze(rec, report_dir=report, closed_loop=False)
    assert result.verdict == ["rangefinder_bias"]
    plots = [f for f in result.report_files if f.startswith("finding1_rangefinder_bias")]
    assert plots and (report / plots[0]).stat().st_size > 10_000


class _Broken(Mass):
    """A candidate whose regressors fail on this flight."""

    def design(self, basis, theta):
        raise ValueError("no regressor for this flight")


def test_a_candidate_that_fails_costs_only_itself(tmp_path, commands):
    rec = _flight(tmp_path, commands, ["mass:delta_kg=0.08"], seed=2)
    broken = _Broken("mass", "broken", ("delta_kg",), "z", "time", "", "thrust")
    result = analyze(rec, closed_loop=False, candidates=[broken, *library()])
    assert result.verdict == ["mass"]
    assert any("mass (broken) could not be evaluated" in w for w in result.read_warnings)
    assert "no regressor for this flight" in " ".join(result.to_json()["warnings"])
