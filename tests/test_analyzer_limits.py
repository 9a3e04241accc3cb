"""The analyzer refuses early: impossible values, an endless or too long file, bad outputs.

Endless files are real named pipes fed by a thread that never stops writing on its own: a
reader that took in the whole file before checking would never return (and the test would
time out), so these tests show the checks run as the file is read.
"""

from __future__ import annotations

import os
import threading

import pytest

from quadgs.analyzer.limits import MAX_FLIGHT_S
from quadgs.analyzer.scenarios import commands_for
from quadgs.cli import main
from quadgs.simulator.batch import simulate


def _schedule(t: float) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.4) if 2.0 <= t < 20.0 else (0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A good 22 s recording: (its path, the lines before the rows, the rows)."""
    path = tmp_path_factory.mktemp("rec") / "good.csv"
    simulate(commands_for(_schedule, 22.0), 22.0, seed=1).write_recording(path)
    lines = path.read_text().splitlines(keepends=True)
    h = next(i for i, s in enumerate(lines) if not s.startswith("#"))
    return path, lines[: h + 1], lines[h + 1 :]


def _analyze(capsys, *args):
    code = main(["analyze", *map(str, args), "--no-replay"])
    out, err = capsys.readouterr()
    return code, out, err.strip()


def _with_cell(rows, index, column, value, header):
    cells = rows[index].rstrip("\n").split(",")
    cells[header.index(column)] = value
    return [*rows[:index], ",".join(cells) + "\n", *rows[index + 1 :]]


@pytest.mark.parametrize(
    ("column", "value", "row", "words"),
    [
        ("pwm1", "1e308", 500, "pwm1 = 1e+308 us is outside the servo's 0..2400"),
        ("pwm2", "-5000", 0, "pwm2 = -5000 us is outside"),
        ("phi", "4.0", 700, "phi = 4 rad is beyond pi"),
        ("heading", "-3", 10, "heading = -3 deg is outside 0..360"),
        ("t_ms", "0", 300, "t_ms does not increase"),
    ],
)
def test_impossible_values_are_refused_with_their_line(
    tmp_path, flight, capsys, column, value, row, words
):
    _, head, rows = flight
    header = head[-1].strip().split(",")
    bad = _with_cell(rows, row, column, value, header)
    if column == "pwm2":  # throughout the flight, as a wrongly scaled log would be
        for i in range(len(bad)):
            bad = _with_cell(bad, i, column, value, header)
    path = tmp_path / "bad.csv"
    path.write_text("".join(head + bad))
    code, out, err = _analyze(capsys, path, "--json", tmp_path / "o.json")
    assert code == 2 and out == "" and len(err.splitlines()) == 1, err
    assert f"{path} line {len(head) + row + 1}: " in err and words in err
    assert not (tmp_path / "o.json").exists()


#: Rows an "endless" pipe writes at most: a reader that read it whole would still end,
#: and the test would fail on the feeder having finished rather than hang.
ENDLESS_MAX_ROWS = 200_000


def _endless_pipe(path, head, rows, bad_at=None):
    """A FIFO that yields ``head``, then the rows again and again with time running on.

    Returns the feeder's state: ``finished`` is set if it wrote all it would before the
    reader stopped reading (``ENDLESS_MAX_ROWS``), ``stop`` ends it.
    """
    os.mkfifo(path)
    header = head[-1].strip().split(",")
    t_col = header.index("t_ms")
    period_ms = len(rows) * 20
    state = {"stop": threading.Event(), "finished": False}

    def feed() -> None:
        try:
            with open(path, "w") as fifo:
                fifo.write("".join(head))
                lap = 0
                while not state["stop"].is_set() and lap * len(rows) < ENDLESS_MAX_ROWS:
                    chunk = []
                    for i, line in enumerate(rows):
                        cells = line.rstrip("\n").split(",")
                        cells[t_col] = str(int(float(cells[t_col])) + lap * period_ms)
                        if bad_at is not None and lap * len(rows) + i == bad_at:
                            cells[header.index("theta")] = "nan"
                        chunk.append(",".join(cells) + "\n")
                    fifo.write("".join(chunk))
                    lap += 1
            state["finished"] = not state["stop"].is_set()
        except BrokenPipeError:
            pass  # the reader stopped reading: what the test waits for

    thread = threading.Thread(target=feed, daemon=True)
    thread.start()
    state["thread"] = thread
    return state


def _analyze_pipe(capsys, path, state):
    try:
        code, _, err = _analyze(capsys, path)
    finally:
        state["stop"].set()
    state["thread"].join(timeout=30)
    assert not state["finished"], "the whole pipe was read before the answer"
    return code, err


def test_an_endless_file_is_refused_at_its_first_bad_line(tmp_path, flight, capsys):
    _, head, rows = flight
    path = tmp_path / "endless.csv"
    code, err = _analyze_pipe(capsys, path, _endless_pipe(path, head, rows, bad_at=3000))
    assert code == 2 and len(err.splitlines()) == 1, err
    assert f"line {len(head) + 3001}: column 'theta' is not a finite number" in err


def test_a_flight_beyond_the_limit_is_refused_at_the_limit(tmp_path, flight, capsys):
    _, head, rows = flight
    path = tmp_path / "endless.csv"
    code, err = _analyze_pipe(capsys, path, _endless_pipe(path, head, rows))
    assert code == 2 and len(err.splitlines()) == 1, err
    assert f"longer than the analyzer's limit of {MAX_FLIGHT_S:.0f} s" in err
    line = int(err.split(" line ")[1].split(":")[0])
    # The first row past the limit: 50 rows a second from the first.
    assert line == len(head) + int(MAX_FLIGHT_S * 50) + 2


def test_bad_output_paths_are_one_line_before_any_work(tmp_path, flight, capsys):
    good, _, _ = flight
    a_file = tmp_path / "taken.txt"
    a_file.write_text("x")
    a_dir = tmp_path / "outdir"
    a_dir.mkdir()
    cases = [
        (("--report", a_file), f"--report {a_file}: is a file"),
        (("--json", a_dir), f"--json {a_dir}: is a directory"),
        (("--json", tmp_path / "no" / "o.json"), f"the directory {tmp_path / 'no'} does not"),
        (("--report", tmp_path / "no" / "plots"), f"the directory {tmp_path / 'no'} does not"),
        (("--json", a_file / "o.json"), f"{a_file} is a file, not a directory"),
    ]
    for flags, words in cases:
        code, out, err = _analyze(capsys, good, *flags)
        # out == "": the analysis (whose summary goes to stdout) never ran.
        assert (code, out, len(err.splitlines())) == (2, "", 1), (flags, err)
        assert words in err and "internal error" not in err, (flags, err)
