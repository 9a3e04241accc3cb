"""Bad input to ``quadgs analyze``: one clear line naming the file and line, exit 2."""

from __future__ import annotations

import json

import pytest

from quadgs.analyzer.scenarios import commands_for
from quadgs.cli import main
from quadgs.effects import parse_effects
from quadgs.protocol.uplink import Var
from quadgs.simulator.batch import simulate


def _schedule(t: float) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.4) if 2.0 <= t < 20.0 else (0.0, 0.0, 0.0)


#: The good flight's vehicle is this much heavier than the model, so that an analysis of a
#: damaged copy has a finding to lose (an empty verdict would match an analyzer that saw
#: nothing at all).
EXTRA_MASS_KG = 0.08


@pytest.fixture(scope="module")
def good_lines(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "good.csv"
    effects = [f"mass:delta_kg={EXTRA_MASS_KG}"]
    simulate(
        commands_for(_schedule, 22.0), 22.0, seed=1, effects=parse_effects(effects)
    ).write_recording(path)
    return path.read_text().splitlines(keepends=True)


def _mass_found(result: dict) -> float:
    """The fitted extra mass [kg] of an analysis that named only the mass."""
    assert result["verdict"] == ["mass"], result["verdict"]
    return result["findings"][0]["parameters"]["delta_kg"]


def _run(tmp_path, text, capsys):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    code = main(["analyze", str(path), "--json", str(tmp_path / "o.json"), "--no-replay"])
    err = capsys.readouterr().err.strip()
    return code, err, path


def _header_index(lines):
    return next(i for i, s in enumerate(lines) if not s.startswith("#"))


def test_missing_columns(tmp_path, good_lines, capsys):
    h = _header_index(good_lines)
    rows = [",".join(s.rstrip("\n").split(",")[:-3]) + "\n" for s in good_lines[h:]]
    code, err, path = _run(tmp_path, "".join(good_lines[:h] + rows), capsys)
    assert code == 2
    assert len(err.splitlines()) == 1
    assert str(path) in err and f"line {h + 1}" in err
    assert "missing columns" in err and "z_ref" in err


def test_non_number(tmp_path, good_lines, capsys):
    h = _header_index(good_lines)
    lines = list(good_lines)
    cells = lines[h + 40].split(",")
    cells[5] = "abc"
    lines[h + 40] = ",".join(cells)
    code, err, path = _run(tmp_path, "".join(lines), capsys)
    assert code == 2 and len(err.splitlines()) == 1
    assert f"line {h + 41}" in err and "not a number" in err and str(path) in err


def test_nan_cell(tmp_path, good_lines, capsys):
    h = _header_index(good_lines)
    lines = list(good_lines)
    cells = lines[h + 60].split(",")
    cells[2] = "nan"
    lines[h + 60] = ",".join(cells)
    code, err, _ = _run(tmp_path, "".join(lines), capsys)
    assert code == 2 and len(err.splitlines()) == 1
    assert f"line {h + 61}" in err and "phi" in err


def test_truncated_file(tmp_path, good_lines, capsys):
    h = _header_index(good_lines)
    text = "".join(good_lines[: h + 120])[:-30]  # cut inside a row, a few seconds in
    code, err, path = _run(tmp_path, text, capsys)
    assert code == 2 and len(err.splitlines()) == 1
    assert str(path) in err and "rows" in err


def test_basic_profile(tmp_path, capsys):
    path = tmp_path / "basic.csv"
    simulate(commands_for(_schedule, 22.0), 22.0, seed=1, profile="basic").write_recording(path)
    code = main(["analyze", str(path), "--json", str(tmp_path / "o.json"), "--no-replay"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert str(path) in err and "basic-profile" in err and "line" in err


def test_missing_file(tmp_path, capsys):
    code = main(["analyze", str(tmp_path / "none.csv"), "--json", str(tmp_path / "o.json")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "none.csv" in err and len(err.splitlines()) == 1


def test_telemetry_divider_is_refused(tmp_path, capsys):
    path = tmp_path / "divided.csv"
    cmds = [(0.2, int(Var.DIVIDER), 2), *commands_for(_schedule, 22.0)]
    simulate(cmds, 22.0, seed=1).write_recording(path)
    code = main(["analyze", str(path), "--json", str(tmp_path / "o.json"), "--no-replay"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert str(path) in err and "40 ms apart" in err


def test_lost_lines_are_filled_in_and_said(tmp_path, good_lines, capsys):
    # One line in twenty lost on the radio: analyzed, the gap's PWM interpolated, and said.
    h = _header_index(good_lines)
    kept = [line for i, line in enumerate(good_lines[h + 1 :]) if i % 20 != 7]
    path = tmp_path / "lossy.csv"
    path.write_text("".join(good_lines[: h + 1] + kept))
    out_json = tmp_path / "o.json"
    assert main(["analyze", str(path), "--json", str(out_json), "--no-replay"]) == 0
    result = json.loads(out_json.read_text())
    lost = len(good_lines) - h - 1 - len(kept)
    assert any(f"{lost} ticks missing" in w for w in result["warnings"])
    assert _mass_found(result) == pytest.approx(EXTRA_MASS_KG, rel=0.2)
    assert f"{lost} ticks missing" in capsys.readouterr().out


def test_another_tools_csv_is_read(tmp_path, good_lines, capsys):
    # No comment lines, columns in another order, an extra column, CRLF line ends: the
    # analysis reads it, says what was unusual, and reaches the verdict of the original.
    h = _header_index(good_lines)
    names = good_lines[h].strip().split(",")
    order = names[::-1]
    rows = ["vbat_v," + ",".join(order)]
    for line in good_lines[h + 1 :]:
        cells = dict(zip(names, line.strip().split(","), strict=True))
        rows.append("11.1," + ",".join(cells[c] for c in order))
    path = tmp_path / "foreign.csv"
    path.write_bytes(("\r\n".join(rows) + "\r\n").encode())
    original = tmp_path / "original.csv"
    original.write_text("".join(good_lines))
    fitted_kg = []
    for p in (path, original):
        out_json = tmp_path / (p.stem + ".json")
        assert main(["analyze", str(p), "--json", str(out_json), "--no-replay"]) == 0
        fitted_kg.append(_mass_found(json.loads(out_json.read_text())))
    out = capsys.readouterr().out
    assert "no '# format: quadrec/1' line" in out
    # The same numbers read from either file: the same fit, to rounding.
    assert fitted_kg[0] == pytest.approx(fitted_kg[1], rel=1e-6)
    assert fitted_kg[1] == pytest.approx(EXTRA_MASS_KG, rel=0.2)


@pytest.mark.parametrize("heading", ["east", "nan", "inf"])
def test_a_set_down_heading_that_is_not_a_number_is_refused(tmp_path, capsys, heading):
    path = tmp_path / "r.csv"
    path.write_text("# format: quadrec/1\n")
    with pytest.raises(SystemExit) as stopped:
        main(["analyze", str(path), "--set-down-heading", heading])
    assert stopped.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()[-1:]
    assert line.endswith(f"--set-down-heading: a heading in degrees from north, got {heading!r}")
