"""What the identified analysis measures beside its fit, on ArduCopter binary logs written
here: the pack's internal resistance from the voltage's swings against the current's, the
thrust per command falling as the pack drains (and the caveat when the vehicle flew
differently at the end), and the accelerometer's vibration and clipping from VIBE."""

from __future__ import annotations

import re

import numpy as np
import pytest
from import_support import ATT, CTUN, PARM, RCOU

from quadgs.analyzer.core import analyze
from quadgs.importers.dataflash_encode import MessageFormat, encode_fmt, encode_message

BAT = MessageFormat(68, "BAT", "Qff", ("TimeUS", "Volt", "Curr"))
VIBE = MessageFormat(69, "VIBE", "QfffI", ("TimeUS", "VibeX", "VibeY", "VibeZ", "Clip0"))
RATE_HZ = 25.0
SPAN_S = 140.0
#: The made-up pack: internal resistance [ohm], and how much thrust per command it loses.
R_OHM = 0.05
LOSS = 0.12


def _height(t: float) -> float:
    return float(np.interp(t, [0, 5, 10, 130, 135, SPAN_S], [0, 0, 3, 3, 0, 0]))


def _write(
    path,
    current: bool = True,
    vibe_z=lambda t: 12.0,
    clip_at_s=None,
    height=_height,
    spread=(1.0, 1.0, 1.0, 1.0),
):
    """A 140 s hover at 3 m: thrust per command falls linearly by LOSS over the hover, so the
    command rises as 1/sqrt(1 - loss); the current swings 4 A with a 12 s period."""
    out = [encode_fmt(f) for f in (PARM, CTUN, RCOU, ATT, BAT, VIBE)]
    for name, value in (("FRAME_CLASS", 1), ("FRAME_TYPE", 1), ("MOT_PWM_MIN", 1000.0)):
        out.append(encode_message(PARM, [0, name, value]))
    out.append(encode_message(PARM, [0, "MOT_PWM_MAX", 2000.0]))
    clips = 0
    for t in np.arange(0.0, SPAN_S, 1.0 / RATE_HZ):
        t_us = 1_000_000 + round(t * 1e6)
        h = height(t)
        loss = LOSS * np.clip((t - 10.0) / 120.0, 0.0, 1.0)
        u = 0.5 / np.sqrt(1.0 - loss) if h > 0 else 0.1
        out.append(encode_message(CTUN, [t_us, u, u, h]))
        pwm = [round(1000 + 1000 * u * (m if h > 0 else 1.0)) for m in spread]
        out.append(encode_message(RCOU, [t_us, *pwm]))
        roll = 2.0 * np.sin(0.7 * t) if h > 0 else 0.0
        out.append(encode_message(ATT, [t_us, roll, roll, 0.0, 0.0, 10.0, 10.0]))
        if round(t * RATE_HZ) % 5 == 0:
            amp = (20.0 + 4.0 * np.sin(2 * np.pi * t / 12.0)) if h > 0 else 0.5
            volt = 12.4 - 0.8 * t / SPAN_S - R_OHM * amp
            out.append(encode_message(BAT, [t_us, volt, amp if current else 0.0]))
            if clip_at_s is not None and abs(t - clip_at_s) < 0.1:
                clips += 3
            out.append(encode_message(VIBE, [t_us, 5.0, 6.0, vibe_z(t), clips]))
    path.write_bytes(b"".join(out))
    return path


def _line(notes: list[str], start: str) -> str:
    found = [n for n in notes if n.startswith(start)]
    assert len(found) == 1, notes
    return found[0]


def test_resistance_and_thrust_per_command_as_the_pack_drains(tmp_path):
    result = analyze(_write(tmp_path / "drain.bin"), report_dir=tmp_path / "report")
    battery = _line(result.notes, "Battery under load")
    resistance_mohm = float(battery.split("drops ")[1].split(" mV")[0])
    assert resistance_mohm == pytest.approx(1000 * R_OHM, rel=0.1)
    trend = _line(result.notes, "Thrust per command fell")
    fell = float(trend.split("fell ")[1].split(" %")[0])
    # Means of the first and last fifth of a linear loss of 12 %: about 2/3 of it apart.
    assert 6.0 < fell < 11.0
    assert "but" not in trend  # the same hover throughout: no caveat
    # Its fifths are of the analysed samples, not of the airborne time the head states.
    assert "from the first to the last fifth of the analysed time" in trend
    assert "battery.png" in result.report_files
    assert (tmp_path / "report" / "battery.png").stat().st_size > 10_000


def test_no_resistance_without_current_and_a_caveat_for_a_change_of_height(tmp_path):
    # The last fifth flown at 1 m, the first at 3 m: the floor's lift is named beside the
    # trend; a log whose current reads 0 gives no resistance.
    def low_late(t: float) -> float:
        return float(np.interp(t, [0, 5, 10, 100, 105, 130, 135, SPAN_S], [0, 0, 3, 3, 1, 1, 0, 0]))

    notes = analyze(_write(tmp_path / "low.bin", current=False, height=low_late)).notes
    assert not any(n.startswith("Battery under load") for n in notes)
    trend = _line(notes, "Thrust per command")
    assert "but it flew at 3.0 m in the first fifth and 1.0 m in the last" in trend


def test_vibration_and_clipping_from_vibe(tmp_path):
    quiet = analyze(_write(tmp_path / "quiet.bin")).notes
    calm = _line(quiet, "Vibration")
    assert "Measuring Vibration guide, for altitude and position hold: acceptable below 30" in calm
    assert "the median is in the acceptable band, never above 30 while airborne" in calm
    assert _line(quiet, "The accelerometer clipped").startswith("The accelerometer clipped 0 ")
    shaky = analyze(
        _write(tmp_path / "shaky.bin", vibe_z=lambda t: 45.0 + 20 * np.sin(t), clip_at_s=60.0)
    ).notes
    vibration = _line(shaky, "Vibration")
    assert "the median is in the possible problems band" in vibration
    assert "median 45" in vibration
    # When and which axis: VibeZ swings over 30 all the time it flies, 5 and 6 on x and y.
    assert "above 30 for " in vibration
    assert "most on z (down): medians x 5, y 6, z 45.4 m/s^2" in vibration
    assert _line(shaky, "The accelerometer clipped").startswith("The accelerometer clipped 3 ")


def test_the_thrust_centre_and_a_yaw_trim_from_the_shares(tmp_path):
    # ArduCopter's quad X: motors 1 and 2 turn counter-clockwise, 3 and 4 clockwise; 1 and 3
    # are the front pair. Clockwise rotors 5 % harder: a yaw trim, the centre in the middle.
    yaw = analyze(_write(tmp_path / "yaw.bin", spread=(1.0, 1.0, 1.05, 1.05))).notes
    line = _line(yaw, "From the motors' shares")
    assert "0.0 % of the arm behind and 0.0 % left" in line or "0.0 % of the arm ahead" in line
    assert "counter-clockwise rotors make 9.3 % less thrust" in line and "a yaw trim" in line
    # The shares cannot tell a trim from one weak motor of the harder-working direction.
    assert "or a weak clockwise motor (a weak_motor finding names it" in line
    # The front pair 5 % harder: the centre of mass 3.4 % of the arm ahead, no yaw trim.
    front = _line(
        analyze(_write(tmp_path / "nose.bin", spread=(1.05, 1.0, 1.05, 1.0))).notes,
        "From the motors' shares",
    )
    assert "is 3.4 % of the arm ahead of" in front and "a yaw trim" not in front


IMU = MessageFormat(71, "IMU", "Qfff", ("TimeUS", "AccX", "AccY", "AccZ"))


def test_thrust_per_command_near_the_floor_against_free_air(tmp_path):
    # Thrust per command 1 + 0.05 m / h: hovers at 0.4 m, 0.8 m and 3 m, the specific thrust
    # from an accelerometer (which the bins need: a twice-differentiated height is too
    # noisy sample by sample).
    knots_t = [0, 5, 7, 17, 19, 29, 33, 60, 65, 70]
    knots_h = [0, 0, 0.4, 0.4, 0.8, 0.8, 3, 3, 0, 0]

    def h_of(t: float) -> float:
        # Smooth steps between the knots: the vertical acceleration stays small.
        k = int(np.clip(np.searchsorted(knots_t, t, side="right") - 1, 0, len(knots_t) - 2))
        x = float(np.clip((t - knots_t[k]) / (knots_t[k + 1] - knots_t[k]), 0.0, 1.0))
        return knots_h[k] + (knots_h[k + 1] - knots_h[k]) * (3 * x**2 - 2 * x**3)

    out = [encode_fmt(f) for f in (PARM, CTUN, RCOU, ATT, IMU)]
    out.append(encode_message(PARM, [0, "FRAME_CLASS", 1.0]))
    dt = 1.0 / RATE_HZ
    for t in np.arange(0.0, 70.0, dt):
        t_us = 1_000_000 + round(t * 1e6)
        h = h_of(t)
        a_up = (h_of(t + dt) - 2 * h + h_of(t - dt)) / dt**2
        thrust = 9.80665 + a_up
        u = np.sqrt(thrust / (4 * 10.0 * (1 + 0.05 / max(h, 0.05)))) if h > 0 else 0.1
        out.append(encode_message(CTUN, [t_us, u, u, h]))
        out.append(encode_message(RCOU, [t_us, *[round(1000 + 1000 * u)] * 4]))
        out.append(encode_message(ATT, [t_us, 0.0, 0.0, 0.0, 0.0, 10.0, 10.0]))
        out.append(encode_message(IMU, [t_us, 0.0, 0.0, -thrust if h > 0 else -9.80665]))
    path = tmp_path / "floor.bin"
    path.write_bytes(b"".join(out))
    result = analyze(path, report_dir=tmp_path / "report")
    line = _line(result.notes, "Near the floor")
    low, mid = (
        float(re.search(rf"([+-][0-9.]+) % at {band} m", line).group(1))
        for band in ("0.25-0.5", "0.5-1")
    )
    # The hovers: (1 + 0.05 / 0.4) / (1 + 0.05 / 3) - 1 = +10.7 %, at 0.8 m +4.5 %; each
    # bin also holds the climbs through it, lower down (more) in the first.
    assert 10.0 < low < 15.0 and 4.0 < mid < 6.5, line
    assert "floor.png" in result.report_files


@pytest.mark.parametrize(
    ("gains", "ground_effect_said"), [((1.10, 1.04), True), ((0.95, 0.978), False)]
)
def test_the_floor_line_reads_ground_effect_only_from_more_lift(gains, ground_effect_said):
    # robert_lefebvre_octo_PM.log lifts 2-5 % less per command below 1.5 m than in free
    # air (its barometer height): it must not be told that is ground effect.
    from quadgs.analyzer.identified_evidence import FloorEvidence, floor_lines

    ev = FloorEvidence(
        np.array([0.5, 1.0, 1.5]), np.array(gains), np.array([4.0, 4.0]), 1.0, 100.0, "CTUN.BarAlt"
    )
    (line,) = floor_lines(ev)
    assert ("More lift per command low down is ground effect" in line) is ground_effect_said
    assert ("so this shows no ground effect" in line) is not ground_effect_said
