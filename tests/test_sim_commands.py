"""Command scripts (CMDS.csv) and the ``quadgs simulate`` command line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from quadgs.cli import main
from quadgs.protocol.recording import read_recording
from quadgs.simulator.commands import (
    Command,
    CommandError,
    as_commands,
    read_commands,
    uplink_stream,
    write_commands,
)


def _write(tmp_path, text, name="cmds.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_reads_sorted_commands_with_names_comments_and_blank_lines(tmp_path):
    path = _write(
        tmp_path,
        "t,var,value\n# take off\n2.0,HEIGHT,127\n\n1.0,4,1\n0.9,height,254\n1.0,5,3\n",
    )
    cmds = read_commands(path)
    assert cmds == (
        Command(0.9, 3, 254),
        Command(1.0, 4, 1),
        Command(1.0, 5, 3),  # equal times keep the file's order
        Command(2.0, 3, 127),
    )


def test_write_then_read_round_trips(tmp_path):
    cmds = (Command(0.1, 1, 200), Command(0.30000000000000004, 7, 2))
    write_commands(tmp_path / "c.csv", cmds)
    assert read_commands(tmp_path / "c.csv") == cmds


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "cmds.csv: empty; expected a header t,var,value"),
        ("time,var,value\n1,1,1\n", "cmds.csv:1: expected the header t,var,value"),
        ("t,var,value\n1,1\n", "cmds.csv:2: expected 3 cells"),
        ("t,var,value\n1,1,1\nx,1,1\n", "cmds.csv:3: time 'x' is not a number"),
        ("t,var,value\n-1,1,1\n", "cmds.csv:2: time '-1' must be >= 0 s"),
        ("t,var,value\n1,ROLLL,1\n", "cmds.csv:2: var 'ROLLL' is not a number or one of ROLL"),
        ("t,var,value\n1,1,255\n", "cmds.csv:2: value '255' must be a whole number in 0..254"),
        ("t,var,value\n1,1,2.5\n", "must be a whole number"),
    ],
)
def test_bad_scripts_name_the_file_and_line(tmp_path, text, message):
    with pytest.raises(CommandError) as info:
        read_commands(_write(tmp_path, text))
    assert message in str(info.value)


def test_as_commands_and_byte_stream():
    cmds = as_commands([(1.0, 2, 10), (0.5, 1, 20)])
    data, t = uplink_stream(cmds)
    assert data.tolist() == [255, 1, 20, 255, 2, 10]
    np.testing.assert_array_equal(t, [0.5, 1.0])
    with pytest.raises(CommandError, match="command 0: var 300"):
        as_commands([(1.0, 300, 1)])


def _script(tmp_path):
    rows = ["t,var,value", "0.9,3,254", "1.0,4,1", "1.5,3,127"]
    rows += [f"{0.6 + 0.05 * k:.2f},5,{k}" for k in range(120)]
    return _write(tmp_path, "\n".join(rows) + "\n")


def test_quadgs_simulate_writes_a_recording_with_truth(tmp_path, capsys):
    out = tmp_path / "rec.csv"
    code = main(
        [
            "simulate",
            "--commands",
            str(_script(tmp_path)),
            "--duration",
            "6",
            "--out",
            str(out),
            "--truth",
            "--effect",
            "ground_effect:k=2",
            "--seed",
            "5",
        ]
    )
    assert code == 0
    rec = read_recording(out)
    assert rec.meta["effects"] == "ground_effect:k=2" and rec.meta["seed"] == "5"
    assert rec.meta["profile"] == "full" and rec.meta["source"] == "sim"
    assert "true_h" in rec.columns and "pwm4" in rec.columns
    assert rec.data["true_h"].max() > 0.3  # it flew
    assert len(rec) == 275  # 0.5 s to 6 s at 50 Hz
    assert "rec.csv: 275 rows" in capsys.readouterr().err


def test_quadgs_simulate_basic_profile(tmp_path):
    out = tmp_path / "basic.csv"
    args = ["simulate", "--commands", str(_script(tmp_path)), "--duration", "2", "--out", str(out)]
    assert main([*args, "--profile", "basic"]) == 0
    rec = read_recording(out)
    assert rec.columns == ("t_ms", "z", "w") and rec.meta["profile"] == "basic"


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--effect", "wind:x=1"], "unknown effect 'wind'"),
        (["--duration", "-3"], "duration must be a positive number"),
    ],
)
def test_quadgs_simulate_bad_input_is_one_line_and_exit_2(tmp_path, capsys, extra, message):
    args = ["simulate", "--commands", str(_script(tmp_path)), "--duration", "2"]
    args += ["--out", str(tmp_path / "x.csv"), *extra]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_quadgs_simulate_missing_or_bad_script(tmp_path, capsys):
    out = str(tmp_path / "x.csv")
    assert (
        main(["simulate", "--commands", str(tmp_path / "no.csv"), "--duration", "2", "--out", out])
        == 2
    )
    assert "no such file" in capsys.readouterr().err
    bad = _write(tmp_path, "t,var,value\n1,1,oops\n", "bad.csv")
    assert main(["simulate", "--commands", str(bad), "--duration", "2", "--out", out]) == 2
    assert "bad.csv:2: value 'oops'" in capsys.readouterr().err


def test_the_shipped_example_script_takes_off_and_lands(tmp_path):
    example = Path(__file__).resolve().parents[1] / "quadgs/simulator/examples/v2_hover.csv"
    out = tmp_path / "hover.csv"
    args = ["simulate", "--commands", str(example), "--duration", "30", "--out", str(out)]
    assert main([*args, "--truth"]) == 0
    data = read_recording(out).data
    assert data["true_h"].max() > 0.35
    assert data["armed"][-1] == 0 and data["true_h"][-1] < 0.06
