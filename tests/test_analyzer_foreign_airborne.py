"""One airborne time for a log of another flight stack: the located flight's (its height past
the source's margin, the Flight line's), stated in the summary's head, in the JSON, and in
every line that reads a channel "while airborne"; the identified model's samples are called
analysed, with what makes one and their seconds outside the located flight. Before, PX4's
esc_status log said "34 s airborne of 40 s" in its head (the analysed samples) and "37 s
airborne" in its Flight line, and its vibration line "of the 36 s airborne" (the analysed
samples' first to last)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from import_support import ATT, CTUN, PARM, RCOU, write_bin_flight
from reallogs_support import needs_reallogs, reallog

from quadgs.analyzer.core import analyze
from quadgs.analyzer.foreign import locate_import
from quadgs.analyzer.identified_basis import sample_seconds
from quadgs.analyzer.report import evidence_title
from quadgs.importers.dataflash_encode import MessageFormat, encode_fmt, encode_message
from quadgs.importers.detect import import_log

HEAD = re.compile(r"^\S+: (\d+) s airborne of (\d+) s; (\d+) s of samples analysed \((.+)\)\.$")
#: Every airborne total a line states: "37 s airborne" and "of the 37 s airborne".
TOTALS = re.compile(r"(?:of the |, )(\d+) s airborne")


def _check_one_airborne_time(result) -> tuple[int, int, str]:
    lines = result.summary().splitlines()
    head = HEAD.match(lines[0])
    assert head, lines[0]
    airborne, analysed = int(head.group(1)), int(head.group(3))
    flight = next(x for x in lines if x.startswith("Flight (from"))
    assert f", {airborne} s airborne." in flight, (lines[0], flight)
    stated = {int(n) for line in lines for n in TOTALS.findall(line)}
    assert stated == {airborne}, [x for x in lines if "airborne" in x]
    data = result.to_json()
    phases = data["diagnostics"]["import"]["phases"]
    assert data["airborne_s"] == pytest.approx(phases["airborne_s"], abs=0.01)
    if "outside the located flight" not in lines[0]:
        assert data["analysed_s"] <= data["airborne_s"]
    assert f"this flight's {analysed} s of analysed samples" in result.summary()
    assert "of airborne samples" not in result.summary()
    # What the log lacks, said once (its Lacks line), not again as a note.
    assert result.summary().count("Lacks: ") == 1 and "the log lacks" not in result.summary()
    return airborne, analysed, head.group(4)


def test_a_dataflash_flight_states_one_airborne_time(tmp_path):
    result = analyze(write_bin_flight(tmp_path / "hover.bin"), closed_loop=False)
    airborne, _, why = _check_one_airborne_time(result)
    # Flown 5-24 s; by the barometer's margin (1 m up, 0.5 m down, the climb traced back)
    # 5.5-22.7 s. The samples analysed reach lower, which the head says with their seconds.
    assert 15 <= airborne <= 18 and "0.5 s from each take-off and touch-down" in why
    assert re.search(r"\d+ s of them outside the located flight", why)


@needs_reallogs
def test_px4s_esc_status_log_states_one_airborne_time():
    result = analyze(reallog("px4/esc_status_log.ulg"), closed_loop=False)
    airborne, analysed, why = _check_one_airborne_time(result)
    # In the air when the log starts (t = 4.0 s), landed at about 41 s (its README: 42 s).
    # Its rows come every 104 ms, a few 208 ms apart: the analysed seconds are the steps.
    assert airborne == 37 and analysed == 36
    assert "not landed by the stack's land detector" in why
    vibration = next(x for x in result.summary().splitlines() if "vibe[2]" in x)
    assert "of the 37 s airborne" in vibration
    # Its moment channels are per block, not windowed: the windows are named.
    assert "No 1 s window of thrust, fx, fy differs significantly" in result.summary()


def test_analysed_seconds_on_an_uneven_time_base():
    # ArduCopter 3.0's text log (robert_lefebvre_octo_PM.log): rows every 0.1 s, one in six
    # 0.2 s after the last (a row not logged), and a 10 s pause in the logging.
    steps = np.tile([0.1, 0.1, 0.1, 0.1, 0.1, 0.2], 100)
    steps[300] = 10.0
    t = np.concatenate([[0.0], np.cumsum(steps)])
    mask = np.ones(len(t), bool)
    # Each sample stands for its step to the next, the pause for three typical steps: 70 s
    # of rows, where a count times the median step says 60 s.
    assert sample_seconds(t, mask) == pytest.approx(70.0 - 0.1 + 0.3, abs=1e-6)
    mask[:301] = False
    assert sample_seconds(t, mask) == pytest.approx(35.0 - 0.1, abs=1e-6)


CTUN_SONAR = MessageFormat(65, "CTUN", "Qffff", ("TimeUS", "ThI", "ThO", "BAlt", "SAlt"))


def test_two_flights_and_a_log_that_ends_out_of_the_range_finders_reach(tmp_path):
    # Up to 3 m for 20-60 s, landed with the motors stopped to 100 s, then up to 40 m where
    # the log stops (a brown-out): the sonar reaches 5 m, and reads 4 m beyond it.
    t = np.arange(0.0, 140.0, 0.1)
    knots = [0, 20, 25, 55, 60, 100, 105, 140]
    height = np.interp(t, knots, [0, 0, 3, 3, 0, 0, 10, 40])
    sonar = np.where(height > 5.0, 4.0, height)
    command = np.where(height > 0, 0.5, 0.0)
    out = [encode_fmt(f) for f in (PARM, CTUN_SONAR, RCOU, ATT)]
    for name, value in {"FRAME_CLASS": 1, "MOT_PWM_MIN": 1000, "MOT_PWM_MAX": 2000}.items():
        out.append(encode_message(PARM, [0, name, value]))
    for tk, h, s, u in zip(t, height, sonar, command, strict=True):
        t_us = 1_000_000 + round(tk * 1e6)
        out.append(encode_message(CTUN_SONAR, [t_us, u, u, h, s]))
        out.append(encode_message(RCOU, [t_us, *[round(1000 + 1000 * u)] * 4]))
        out.append(encode_message(ATT, [t_us, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    path = tmp_path / "two.bin"
    path.write_bytes(b"".join(out))
    log = locate_import(import_log(path))
    flights = log.to_json()["phases"]["flights"]
    assert len(flights) == 2 and flights[1][1] == pytest.approx(139.9, abs=0.2)
    flight = next(x for x in log.lines() if x.startswith("Flight"))
    assert flight.startswith("Flight (from height_range_m): 2 flights: take-off at 2"), flight
    assert re.search(
        r"landing at 59\.\d s; take-off at 10[01]\.\d s, landing after the log", flight
    )
    assert (
        "it stops 40 m up by CTUN.BAlt (the range finder, out of its reach, says 4.0 m) with"
        in flight
    )


def test_a_collective_only_log_says_why_it_has_no_attitude_response(tmp_path):
    # ArduCopter 3.0's text logs have no per-motor rows: the collective stands for them all.
    out = [encode_fmt(f) for f in (PARM, CTUN, ATT)]
    out.append(encode_message(PARM, [0, "FRAME_CLASS", 1]))
    for tk in np.arange(0.0, 40.0, 0.1):
        h = float(np.interp(tk, [0, 5, 8, 32, 35, 40], [0, 0, 2, 2, 0, 0]))
        u = 0.5 if h > 0 else 0.05
        roll = 2.0 * np.sin(tk) if h > 0 else 0.0
        t_us = 1_000_000 + round(tk * 1e6)
        out.append(encode_message(CTUN, [t_us, u, u, h]))
        out.append(encode_message(ATT, [t_us, roll, roll, 0.0, 0.0, 0.0, 0.0]))
    path = tmp_path / "collective.bin"
    path.write_bytes(b"".join(out))
    result = analyze(path, closed_loop=False)
    assert "the collective command for every motor" in result.notes[0], result.summary()
    assert "attitude response not identified (no per-motor command)" in result.notes[0]


def test_the_evidence_title_says_what_its_rms_is_of():
    # The X8's drag: the text gives the held-out samples' RMS (0.3155 to 0.2287 m/s^2), the
    # figure its 1 s windows' (0.278 to 0.15): each says which it is.
    title = evidence_title(0, "drag", "fx", (0.278, 0.15), "m/s^2", True, True)
    assert title == (
        "finding 1, drag: the fx residual it removes on held-out time "
        "(RMS of its 1 s windows 0.278 -> 0.15 m/s^2)"
    )
    one_panel = evidence_title(
        0, "weak_motor motor 2", "moment_roll", (0.125, 0.04), "-", False, False
    )
    assert (
        one_panel.splitlines()[1].startswith("the moment_roll residual")
        and "windows" not in one_panel
    )
