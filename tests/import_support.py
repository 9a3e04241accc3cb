"""A made-up ArduPilot flight written as a DataFlash binary log, for the dashboard's and the
importers' tests (no shared file needed): 30 s, take-off at 5 s to a 1.5 m hover, landing at
24 s."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadgs.cli import main
from quadgs.importers.dataflash_encode import MessageFormat, encode_fmt, encode_message

PARM = MessageFormat(64, "PARM", "QNf", ("TimeUS", "Name", "Value"))
CTUN = MessageFormat(65, "CTUN", "Qfff", ("TimeUS", "ThI", "ThO", "BAlt"))
RCOU = MessageFormat(66, "RCOU", "QHHHH", ("TimeUS", "C1", "C2", "C3", "C4"))
ATT = MessageFormat(
    67, "ATT", "Qcccccc", ("TimeUS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw")
)
MODE = MessageFormat(68, "MODE", "QMB", ("TimeUS", "Mode", "ModeNum"))
DURATION_S = 30.0
RATE_HZ = 50.0
HOVER_M = 1.5


def height_m(t_s: np.ndarray) -> np.ndarray:
    """The flight's barometric height [m] at ``t_s`` [s] (t = 0 at the first row)."""
    return np.interp(t_s, [0, 5, 8, 20, 24, 30], [0, 0, HOVER_M, HOVER_M, 0, 0])


def roll_deg(t_s: np.ndarray) -> np.ndarray:
    """Roll [deg]: a slow sway while airborne."""
    return np.where(height_m(t_s) > 0, 3.0 * np.sin(t_s), 0.0)


def write_bin_flight(path: Path) -> Path:
    """Write the flight to ``path``; returns it."""
    out = [encode_fmt(f) for f in (PARM, CTUN, RCOU, ATT, MODE)]
    for name, value in (("FRAME_CLASS", 1), ("MOT_PWM_MIN", 1000), ("MOT_PWM_MAX", 2000)):
        out.append(encode_message(PARM, [0, name, value]))
    t0_us = 2_000_000
    out.append(encode_message(MODE, [t0_us, 2, 2]))
    for t in np.arange(0.0, DURATION_S, 1.0 / RATE_HZ):
        t_us = t0_us + round(t * 1e6)
        h = float(height_m(np.array(t)))
        thrust = 0.45 if h > 0 else 0.1
        out.append(encode_message(CTUN, [t_us, thrust, thrust, h]))
        pwm = round(1000 + 1000 * thrust)
        out.append(encode_message(RCOU, [t_us, pwm, pwm + 10, pwm + 20, pwm + 30]))
        roll = float(roll_deg(np.array(t)))
        out.append(encode_message(ATT, [t_us, roll, roll, 0.0, 0.0, 45.0, 45.0]))
    path.write_bytes(b"".join(out))
    return path


def cli_error(args: list[str], capsys) -> str:
    """Run the CLI on ``args``: exit 2 with one line on stderr and no traceback; the line."""
    assert main(args) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in captured.err + captured.out
    return err
