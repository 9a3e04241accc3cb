"""A barometer that drifts and steps, and a battery that sags, as the LogAnalyzer's
underpowered.log showed them (ArduCopter 3.0: BarAlt climbed 5 m while the sonar held the
vehicle within 1.5 m of the floor, dipped metres under prop wash at each touch, and the
sonar read its maximum on the floor). Reproduced with the project's DataFlash writer: the
flight is located from the range finder's in-air readings, the barometer's drift is taken
off, its steps are left out, and the battery sag the fit states agrees with the thrust per
command the log itself shows."""

from __future__ import annotations

import re

import numpy as np
import pytest

from quadgs.analyzer.core import analyze
from quadgs.analyzer.identified_basis import IdentifiedBasis
from quadgs.analyzer.identified_effects import identified_candidates
from quadgs.importers.dataflash_encode import MessageFormat, encode_fmt, encode_message
from quadgs.importers.detect import import_log
from quadgs.importers.phases import locate_phases

PARM = MessageFormat(64, "PARM", "QNf", ("TimeUS", "Name", "Value"))
CTUN = MessageFormat(65, "CTUN", "Qffff", ("TimeUS", "ThI", "ThO", "BAlt", "SAlt"))
RCOU = MessageFormat(66, "RCOU", "QHHHH", ("TimeUS", "C1", "C2", "C3", "C4"))
ATT = MessageFormat(
    67, "ATT", "Qcccccc", ("TimeUS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw")
)
BAT = MessageFormat(68, "BAT", "Qff", ("TimeUS", "Volt", "Curr"))
RATE_HZ = 25.0
TAKEOFF_S, LANDING_S, END_S = 10.0, 190.0, 200.0
DRIFT_M = 4.0
V0, V1 = 12.4, 10.8
#: Where the barometer dips under prop wash while the sonar reads the vehicle steady [s].
DIP_S = (100.0, 102.0)


def _height(t: np.ndarray) -> np.ndarray:
    """The true height [m]: up to 0.7 m, a slow wander, down again."""
    wander = 0.15 * np.sin(2 * np.pi * t / 23.0)
    up = np.interp(
        t, [0, TAKEOFF_S, TAKEOFF_S + 2, LANDING_S - 2, LANDING_S, END_S], [0, 0, 1, 1, 0, 0]
    )
    return up * (0.7 + wander)


def _voltage(t: np.ndarray) -> np.ndarray:
    return np.interp(t, [0, END_S], [V0, V1])


def write_flight(path, dip: bool = True, power: float = 2.0):
    """The flight as an ArduCopter binary log: four motors holding the height, their
    command rising as the voltage falls (thrust per command going with (V/V0)^power)."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, END_S, 1.0 / RATE_HZ)
    h = _height(t)
    air = h > 0.01
    # Thrust = k (V/V0)^2 sum(u^2) = g at hover: u = u0 V0 / V.
    u = np.where(air, 0.5 * (V0 / _voltage(t)) ** (power / 2), 0.08)
    # It wanders up and part of the way back (warming, then the weather): no straight line
    # between the ends of the log.
    baro = (
        h + np.interp(t, [0, 120, END_S], [0, DRIFT_M, DRIFT_M / 2]) + rng.normal(0, 0.05, len(t))
    )
    if dip:
        baro[(t >= DIP_S[0]) & (t < DIP_S[1])] -= 3.0
    # A sonar under 0.3 m of the floor reads its maximum.
    sonar = np.where(h > 0.3, h, 7.0)
    roll = np.where(air, 2.0 * np.sin(t), 0.0)
    out = [encode_fmt(f) for f in (PARM, CTUN, RCOU, ATT, BAT)]
    params = {"FRAME_CLASS": 1, "FRAME_TYPE": 1, "MOT_PWM_MIN": 1000, "MOT_PWM_MAX": 2000}
    out += [encode_message(PARM, [0, name, value]) for name, value in params.items()]
    for k, tk in enumerate(t):
        t_us = 1_000_000 + round(tk * 1e6)
        out.append(encode_message(CTUN, [t_us, u[k], u[k], baro[k], sonar[k]]))
        out.append(encode_message(RCOU, [t_us, *[round(1000 + 1000 * u[k])] * 4]))
        out.append(encode_message(ATT, [t_us, roll[k], roll[k], 0.0, 0.0, 0.0, 0.0]))
        if k % 5 == 0:
            current = 20.0 if air[k] else 1.0
            out.append(encode_message(BAT, [t_us, _voltage(np.array(tk)), current]))
    path.write_bytes(b"".join(out))
    return path


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    return write_flight(tmp_path_factory.mktemp("drift") / "drift.bin")


def test_the_flight_is_located_past_the_barometers_drift(flight):
    phases = locate_phases(import_log(flight))
    assert phases.height_source == "height_baro_m"
    said = re.search(r"CTUN.BAlt drifts ([0-9.]+) m against CTUN.SAlt", phases.height_note)
    # Up 4 m by 120 s, of which the sonar sees 110 s in the air, smoothed over 30 s.
    assert said and 3.0 < float(said.group(1)) < 4.0, phases.height_note
    assert phases.takeoff_s == pytest.approx(TAKEOFF_S, abs=2.0)
    assert phases.landing_s == pytest.approx(LANDING_S, abs=2.0)
    # The drift is gone: the height holds near 0.7 m to the end of the flight.
    late = (phases.t_s > 150) & (phases.t_s < 180)
    assert np.median(phases.height_m[late]) == pytest.approx(0.7, abs=0.25)


def test_the_battery_sag_stated_agrees_with_the_logs_own_thrust_per_command(flight):
    result = analyze(flight)
    text = "\n".join([*result.context, *result.read_warnings])
    assert "steps away from the range finder" in text
    # No caveat of a height change the vehicle never made.
    assert "the floor lifts more" not in text
    sag = [f for f in result.findings if f.effect == "battery_sag"]
    assert sag, [f.effect for f in result.findings]
    p = sag[0].parameters
    measured, fitted = p["measured_change_first_to_last_fifth"], p["change_first_to_last_fifth"]
    # The truth over the fifths: (V/V0)^2 between fifths of 180 s airborne.
    air_t = np.linspace(TAKEOFF_S + 1, LANDING_S - 1, 500)
    v = _voltage(air_t)
    truth = (np.mean(v[-100:]) / np.mean(v[:100])) ** 2 - 1
    assert measured == pytest.approx(truth, abs=0.04)
    assert fitted == pytest.approx(measured, abs=0.05)
    # Stated over the voltages the log measures the thrust per command at, and no further:
    # the fifths' 10 s means under load, the law at the last voltage only in the JSON.
    words = sag[0].explanation
    said = re.search(r"at ([0-9.]+) and ([0-9.]+) V under load \(10 s means, over which", words)
    assert said, words
    first, last = (float(v) for v in said.groups())
    assert first == pytest.approx(np.mean(v[:100]), abs=0.05)
    assert last == pytest.approx(np.mean(v[-100:]), abs=0.05)
    assert "stated over that range only" in words and "last voltage" not in words
    # Fifths of the analysed samples, which the head counts apart from the airborne time.
    assert re.search(r"to the last fifth \([0-9]+-[0-9]+ s\) of the analysed time", words)
    assert "thrust_loss_at_end" not in sag[0].to_json()["parameters"]
    assert 0 < sag[0].to_json()["derived"]["loss_at_last_voltage"] < 0.5


CTUN_BARO = MessageFormat(65, "CTUN", "Qfff", ("TimeUS", "ThI", "ThO", "BAlt"))


def test_a_take_off_is_placed_where_the_climb_starts_not_at_the_margin(tmp_path):
    # A barometer alone needs a 1 m margin; climbing at 0.4 m/s from 5 s it crosses that
    # 2.5 s after leaving the floor (ArduCopter 3.1's mechanical_fail.log: 3 s late).
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 40.0, 1.0 / RATE_HZ)
    h = np.interp(t, [0, 5, 12.5, 30, 37.5, 40], [0, 0, 3, 3, 0, 0])
    # The motors spool up from 2 s and their wash lifts the barometer 0.4 m on the floor,
    # fading as the vehicle climbs away.
    baro = h + rng.normal(0, 0.05, len(t)) + np.interp(t, [0, 2, 2.5, 5, 7], [0, 0, 0.4, 0.4, 0])
    u = np.where((t > 2) & (t < 38), 0.5, 0.05)
    out = [encode_fmt(f) for f in (PARM, CTUN_BARO, RCOU, ATT)]
    for name, value in {"FRAME_CLASS": 1, "MOT_PWM_MIN": 1000, "MOT_PWM_MAX": 2000}.items():
        out.append(encode_message(PARM, [0, name, value]))
    for k, tk in enumerate(t):
        t_us = 1_000_000 + round(tk * 1e6)
        out.append(encode_message(CTUN_BARO, [t_us, u[k], u[k], baro[k]]))
        out.append(encode_message(RCOU, [t_us, *[round(1000 + 1000 * u[k])] * 4]))
        out.append(encode_message(ATT, [t_us, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    path = tmp_path / "climb.bin"
    path.write_bytes(b"".join(out))
    phases = locate_phases(import_log(path))
    assert phases.height_source == "height_baro_m"
    assert phases.takeoff_s == pytest.approx(5.0, abs=1.0)


def test_a_battery_sag_that_disagrees_with_the_log_is_refused(flight):
    # The rule on the flight's own basis: the fitted law at its fitted strength agrees with
    # the log's thrust per command; three times as strong it does not, and is refused.
    basis = IdentifiedBasis(import_log(flight))
    sag = next(c for c in identified_candidates(basis) if c.effect == "battery_sag")
    se = np.array([0.01])
    assert sag.implausible(basis, None, np.array([1.0]), se) == ""
    refused = sag.implausible(basis, None, np.array([3.0]), se)
    assert "where the log measures" in refused and "follows something else" in refused


def test_a_sag_past_what_the_voltage_explains_is_refused(tmp_path):
    # Thrust per command falling with (V/V0)^5: the log measures it and the fit agrees, but
    # the voltage alone gives (V/V0)^2; at 2.5 times that something else is at work.
    basis = IdentifiedBasis(import_log(write_flight(tmp_path / "p5.bin", power=5.0)))
    sag = next(c for c in identified_candidates(basis) if c.effect == "battery_sag")
    assert basis.battery.gain_change < -0.35
    se = np.array([0.01])
    refused = sag.implausible(basis, None, np.array([2.5]), se)
    assert "times the" in refused and "that (V/V0)^2 gives for the voltage's fall" in refused
    # The (V/V0)^2 flight's own fit stays (the rule is no bar to a battery's real sag).
    plain = IdentifiedBasis(import_log(write_flight(tmp_path / "p2.bin")))
    sag2 = next(c for c in identified_candidates(plain) if c.effect == "battery_sag")
    assert sag2.implausible(plain, None, np.array([1.0]), se) == ""
