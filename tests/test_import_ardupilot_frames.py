"""ArduPilot logs carry their motor layout: FRAME_CLASS/FRAME_TYPE (3.5 on) or FRAME (3.0-3.4)
and the motor count give each motor's direction and spin in ArduCopter's numbering, and the
identified vehicle balances its moments with them."""

from __future__ import annotations

import numpy as np
import pytest
from reallogs_support import needs_reallogs, reallog

from quadgs.analyzer.core import analyze
from quadgs.importers.ardupilot_frames import LAYOUTS, frame_geometry
from quadgs.importers.dataflash_encode import MessageFormat, encode_fmt, encode_message
from quadgs.importers.detect import import_log
from quadgs.importers.rotations import quat_to_euler_rad
from quadgs.simulator.multirotor import (
    Leg,
    MultirotorEffects,
    random_airframe,
    simulate_multirotor,
)

OCTO = "ardupilot/robert_lefebvre_octo_PM.log"


@pytest.mark.parametrize("key", sorted(LAYOUTS))
def test_every_layout_balances(key):
    # Equal thrust on every motor makes no moment, and the spins cancel; motors on one arm of
    # a coaxial frame turn opposite ways.
    layout = LAYOUTS[key]
    angle = np.radians([a for a, _ in layout])
    spin = np.array([s for _, s in layout])
    assert np.hypot(np.cos(angle).sum(), np.sin(angle).sum()) < 1e-9
    assert spin.sum() == 0
    for a in set(np.round(angle, 6)):
        same = np.isclose(angle, a)
        assert same.sum() == 1 or spin[same].sum() == 0, key


def test_the_quad_x_and_the_plus_frames_by_the_numbers():
    # ArduCopter's quad X: motor 1 front right counter-clockwise, 3 front left clockwise.
    quad = frame_geometry({"FRAME_CLASS": 1, "FRAME_TYPE": 1}, 4)
    assert quad is not None
    np.testing.assert_allclose(quad.position_m[0], [np.sqrt(0.5), np.sqrt(0.5), 0.0])
    np.testing.assert_allclose(quad.position_m[2], [np.sqrt(0.5), -np.sqrt(0.5), 0.0])
    assert list(quad.spin) == [-1, -1, 1, 1]
    # The old FRAME parameter with the motor count: a hexa + has motor 1 on the nose.
    hexa = frame_geometry({"FRAME": 0}, 6)
    assert hexa is not None and "FRAME 0 with 6 motors" in hexa.words
    np.testing.assert_allclose(hexa.position_m[0], [1.0, 0.0, 0.0], atol=1e-12)
    # A frame not tabled (a tricopter), or a count that disagrees, says nothing.
    assert frame_geometry({"FRAME_CLASS": 7}, 3) is None
    assert frame_geometry({"FRAME": 1}, 5) is None


@needs_reallogs
def test_the_shared_octo_text_log_gets_the_octa_x_layout():
    # FRAME 1 (X) and the MOT format's eight motors: ArduCopter's octa X, motor 1 at 22.5 deg
    # right of the nose turning clockwise, motor 3 at 67.5 deg counter-clockwise.
    v = import_log(reallog(OCTO)).vehicle
    assert v.motor_count == 8
    assert v.motor_position_m.shape == (8, 3)
    angles = np.degrees(np.arctan2(v.motor_position_m[:, 1], v.motor_position_m[:, 0]))
    np.testing.assert_allclose(angles, [22.5, -157.5, 67.5, 157.5, -22.5, -112.5, -67.5, 112.5])
    assert list(v.motor_spin) == [1, 1, -1, -1, -1, -1, 1, 1]
    assert any("FRAME 1 with 8 motors" in f for f in v.facts_from)


PARM = MessageFormat(64, "PARM", "QNf", ("TimeUS", "Name", "Value"))
RCOU = MessageFormat(65, "RCOU", "QHHHHHH", ("TimeUS", *(f"C{i}" for i in range(1, 7))))
ATT = MessageFormat(
    66, "ATT", "QccccCC", ("TimeUS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw")
)
IMU = MessageFormat(
    67, "IMU", "Qffffff", ("TimeUS", "GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ")
)
BARO = MessageFormat(68, "BARO", "Qf", ("TimeUS", "Alt"))


def _hexa_bin(path, weak_motor):
    """A simulated hexa X with a weak motor as an ArduCopter 3.5+ DataFlash log (PX4's hexa X
    numbering is ArduCopter's: the simulation's motor i is the log's)."""
    params = random_airframe(np.random.default_rng(7), 6)
    plan = [
        Leg((0.0, 0.0, 0.0), 1.5),
        Leg((0.0, 0.0, -2.0), 4.0),
        Leg((3.0, 0.0, -2.0), 6.0),
        Leg((3.0, 3.0, -2.5), 6.0),
        Leg((3.0, 3.0, 0.05), 4.0),
        Leg((3.0, 3.0, 0.05), 1.0),
    ]
    effects = MultirotorEffects(weak_motor=weak_motor, weak_loss=0.3)
    flight = simulate_multirotor(params, plan, effects, 7)
    c = flight.columns
    out = [encode_fmt(f) for f in (PARM, RCOU, ATT, IMU, BARO)]
    for name, value in (("FRAME_CLASS", 2), ("FRAME_TYPE", 1)):
        out.append(encode_message(PARM, [0, name, value]))
    out += [
        encode_message(PARM, [0, n, v]) for n, v in (("MOT_PWM_MIN", 1000), ("MOT_PWM_MAX", 2000))
    ]
    q = np.column_stack([c[f"q{i}"] for i in range(4)])
    euler = np.degrees(quat_to_euler_rad(q))
    for k, t in enumerate(flight.t_s):
        t_us = 1_000_000 + round(t * 1e6)
        pwm = [round(1000 + 1000 * u) for u in flight.motor_command[k]]
        out.append(encode_message(RCOU, [t_us, *pwm]))
        sp = (c["roll_sp"][k], c["pitch_sp"][k], c["yaw_sp"][k])
        att = [np.degrees(sp[0]), euler[k, 0], np.degrees(sp[1]), euler[k, 1]]
        out.append(encode_message(ATT, [t_us, *att, np.degrees(sp[2]) % 360, euler[k, 2] % 360]))
        imu = [c[n][k] for n in ("p", "q", "r", "ax", "ay", "az")]
        out.append(encode_message(IMU, [t_us, *imu]))
        out.append(encode_message(BARO, [t_us, -c["z"][k]]))
    path.write_bytes(b"".join(out))
    return path


def test_a_weak_motor_of_an_ardupilot_hexa_is_named_in_its_numbering(tmp_path):
    log = _hexa_bin(tmp_path / "hexa.bin", weak_motor=5)
    table = import_log(log)
    assert table.vehicle.motor_spin is not None
    result = analyze(log, closed_loop=False)
    weak = [f for f in result.findings if f.effect == "weak_motor"]
    assert [f.parameters["motor"] for f in weak] == [5], result.summary()
    assert weak[0].parameters["loss"] == pytest.approx(0.3, abs=0.06)
    assert not any("weak-motor test is not run" in w for w in result.read_warnings)
    assert not any("assumed" in w for w in result.read_warnings)
