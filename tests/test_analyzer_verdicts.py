"""The analyzer on seeded simulator flights: no effect -> verdict [], clear effects named."""

from __future__ import annotations

import json

import pytest

from analyzer.core import analyze
from analyzer.scenarios import commands_for
from quadgs.cli import main
from simulator.batch import simulate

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
    simulate(commands, DURATION_S, seed=seed, effects=effects, truth=True).write_recording(path)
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
