"""What an ArduCopter log says about a vehicle's margin, on made-up DataFlash logs shaped like
ArduPilot's own LogAnalyzer examples (an underpowered quad whose sonar reads its maximum on
the ground; a quad that loses a motor and tumbles): the range finder that cannot be the
height, a hover near full command, a motor flat out, control lost and the samples after it
left out of the identification, body rates taken from the attitude where the log has no gyro."""

from __future__ import annotations

import numpy as np

from quadgs.analyzer.core import analyze
from quadgs.analyzer.identified import samples_of
from quadgs.importers.dataflash_encode import MessageFormat, encode_fmt, encode_message
from quadgs.importers.detect import import_log
from quadgs.importers.phases import locate_phases

PARM = MessageFormat(64, "PARM", "QNf", ("TimeUS", "Name", "Value"))
CTUN = MessageFormat(65, "CTUN", "Qffff", ("TimeUS", "ThI", "ThO", "BAlt", "SAlt"))
RCOU = MessageFormat(66, "RCOU", "QHHHH", ("TimeUS", "C1", "C2", "C3", "C4"))
ATT = MessageFormat(
    67, "ATT", "Qcccccc", ("TimeUS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw")
)
RATE_HZ = 25.0
T0_US = 3_000_000


def _height_m(t: float) -> float:
    """On the floor 5 s, up to 2 m by 9 s, held, down by 56 s."""
    return float(np.interp(t, [0, 5, 9, 52, 56, 60], [0, 0, 2.0, 2.0, 0, 0]))


def _write(path, hover_cmd: float, sonar_on_floor_m: float | None, fail_at_s: float | None):
    rng = np.random.default_rng(3)
    out = [encode_fmt(f) for f in (PARM, CTUN, RCOU, ATT)]
    for name, value in (("FRAME_CLASS", 1), ("FRAME_TYPE", 1)):
        out.append(encode_message(PARM, [0, name, value]))
    out.append(encode_message(PARM, [0, "MOT_PWM_MIN", 1000]))
    out.append(encode_message(PARM, [0, "MOT_PWM_MAX", 2000]))
    roll = 0.0
    for t in np.arange(0.0, 60.0, 1.0 / RATE_HZ):
        t_us = T0_US + round(t * 1e6)
        h = _height_m(t)
        air = h > 0.05
        cmd = hover_cmd + 0.02 * np.sin(0.7 * t) if air else 0.0
        motors = np.full(4, cmd) + (0.01 * rng.standard_normal(4) if air else 0.0)
        des_roll = 4.0 * np.sin(0.5 * t) if air else 0.0
        if fail_at_s is not None and t >= fail_at_s and air:
            # Motor 3 stops; the others go flat out. The vehicle hangs at 60 deg of roll for
            # 3 s (still high enough to count as airborne), then rolls over and falls.
            motors = np.array([1.0, 1.0, 0.0, 1.0])
            hanging = t < fail_at_s + 3.0
            roll = min(roll + 12.0, 60.0 if hanging else 170.0)
            h = 2.0 if hanging else max(0.0, 2.0 - 0.8 * (t - fail_at_s - 3.0) ** 2)
        else:
            roll = des_roll + 0.5 * rng.standard_normal() if air else 0.0
        sonar = 0.3 + h if air else (sonar_on_floor_m or 0.3)
        out.append(encode_message(CTUN, [t_us, cmd, cmd, h + 0.02 * rng.standard_normal(), sonar]))
        pwm = [round(1000 + 1000 * float(np.clip(m, 0, 1))) for m in motors]
        out.append(encode_message(RCOU, [t_us, *pwm]))
        out.append(encode_message(ATT, [t_us, des_roll, roll, 0.0, 0.0, 30.0, 30.0]))
    path.write_bytes(b"".join(out))
    return path


def test_a_range_finder_that_reads_high_on_the_floor_is_not_the_height(tmp_path):
    table = import_log(_write(tmp_path / "sonar.bin", 0.5, 7.65, None))
    phases = locate_phases(table)
    assert phases.height_source == "height_baro_m"
    assert 5.0 <= phases.takeoff_s < 8.0, phases.takeoff_s  # the barometer counts from 1 m up
    samples = samples_of(table)
    assert any("reads higher with the motors at rest" in w for w in samples.warnings)
    # A range finder that reads low on the floor stays the preferred height.
    good = locate_phases(import_log(_write(tmp_path / "good.bin", 0.5, None, None)))
    assert good.height_source == "height_range_m"


def test_a_hover_near_full_command_is_called_underpowered(tmp_path):
    heavy = analyze(_write(tmp_path / "heavy.bin", 0.86, None, None)).summary()
    assert "little margin" in heavy, heavy
    light = analyze(_write(tmp_path / "light.bin", 0.5, None, None)).summary()
    assert "little margin" not in light, light


def test_control_lost_after_a_motor_stops_is_said_and_left_out(tmp_path):
    path = _write(tmp_path / "fail.bin", 0.5, None, 40.0)
    samples = samples_of(import_log(path))
    assert samples.lost_control is not None
    t_lost, worst = samples.lost_control
    assert 40.0 <= t_lost < 41.5 and worst > 100.0
    assert not samples.airborne[samples.t_s >= t_lost].any()
    assert "body rates" in samples.sources  # no IMU in the log: from the attitude's slope
    summary = analyze(path).summary()
    assert f"Control was lost at {t_lost:.1f} s" in summary, summary
    assert "identified from the flight before it" in summary
