"""``quadgs analyze --trace``: the model search says, round by round, what it tried and why."""

from __future__ import annotations

import re

import pytest
from sim_support import doublet_hover

from quadgs.analyzer.scenarios import commands_for
from quadgs.cli import main
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate

DURATION_S = 40.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A 40 s doublet hover with a 12 ms delay and a 60 g payload."""
    path = tmp_path_factory.mktemp("trace") / "flight.csv"
    simulate(
        commands_for(doublet_hover, DURATION_S),
        DURATION_S,
        seed=5,
        effects=parse_effects(["latency:s=0.012", "mass:delta_kg=0.06"]),
    ).write_recording(path)
    return path


def test_the_trace_names_each_round_its_tests_and_what_entered(recording, tmp_path, capsys):
    trace = tmp_path / "trace.txt"
    code = main(["analyze", str(recording), "--no-replay", "--trace", str(trace)])
    assert code == 0
    summary = capsys.readouterr().out
    lines = trace.read_text().splitlines()
    assert lines[0].startswith("round 1 on nothing: ")
    entered = [line.split("entered: ")[1].split(" (")[0] for line in lines if "  entered: " in line]
    # Every tested candidate carries its numbers and its verdict.
    tested = [t for line in lines if line.startswith("round ") for t in line.split("; ")]
    assert any(re.search(r"\[chi2 \d+, ic -?\d+, Wald [\d.]+, held-out", t) for t in tested)
    assert any(t.endswith("]: passes") for t in tested)
    final = [line for line in lines if line.startswith("accepted: ")][-1]
    accepted = final.removeprefix("accepted: ").split(", ")
    assert {"latency", "mass"} <= {a.split(" (")[0] for a in accepted}
    assert set(accepted) <= set(entered)
    for label in accepted:
        assert label.split(" (")[0] in summary


def test_the_trace_goes_to_stderr_without_a_file(recording, capsys):
    assert main(["analyze", str(recording), "--no-replay", "--trace"]) == 0
    err = capsys.readouterr().err
    assert "round 1 on nothing: " in err
    assert "\naccepted: " in err


def test_a_trace_into_a_directory_is_refused_in_one_line(recording, tmp_path, capsys):
    assert main(["analyze", str(recording), "--trace", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"quadgs analyze: --trace {tmp_path}: is a directory; give a file name"
