"""Importers on made-up and damaged logs: one line naming the file and what is wrong, exit 2;
the binary DataFlash reader against its encoder; the generic bracket reader; the text
DataFlash clock; the flight phases on a known flight."""

from __future__ import annotations

import gzip

import numpy as np
import pytest
from import_support import cli_error
from reallogs_support import REALLOGS

from quadgs.importers.bracket import read_bracket_tables
from quadgs.importers.dataflash_encode import MessageFormat, encode_fmt, encode_message
from quadgs.importers.detect import import_log
from quadgs.importers.phases import locate_phases
from quadgs.importers.table import FlightTable, Series, VehicleFacts

CTUN = MessageFormat(65, "CTUN", "Qfff", ("TimeUS", "ThI", "ThO", "BAlt"))
RCOU = MessageFormat(66, "RCOU", "QHHHH", ("TimeUS", "C1", "C2", "C3", "C4"))
ATT = MessageFormat(
    67, "ATT", "Qcccccc", ("TimeUS", "DesRoll", "Roll", "DesPitch", "Pitch", "DesYaw", "Yaw")
)
PARM = MessageFormat(64, "PARM", "QNf", ("TimeUS", "Name", "Value"))
MODE = MessageFormat(68, "MODE", "QMB", ("TimeUS", "Mode", "ModeNum"))


def _bin_log(n: int = 200) -> bytes:
    out = b"".join(encode_fmt(f) for f in (PARM, CTUN, RCOU, ATT, MODE))
    for name, value in (("FRAME_CLASS", 1), ("MOT_PWM_MIN", 1000), ("MOT_PWM_MAX", 2000)):
        out += encode_message(PARM, [0, name, value])
    out += encode_message(MODE, [500_000, 5, 5])
    for i in range(n):
        t_us = 1_000_000 + 10_000 * i
        out += encode_message(CTUN, [t_us, 0.5, 0.25 + 0.001 * i, 0.01 * i])
        out += encode_message(RCOU, [t_us, 1100 + i, 1200, 1300, 1400])
        out += encode_message(ATT, [t_us, 1.0, 2.0, -3.0, -4.0, 90.0, 91.5])
    return out


def test_dataflash_binary_round_trip(tmp_path):
    path = tmp_path / "flight.bin"
    path.write_bytes(_bin_log())
    table = import_log(path)
    assert table.kind == "ardupilot-bin" and table.motor_count == 4
    np.testing.assert_allclose(
        table["collective_cmd"].values, 0.25 + 0.001 * np.arange(200), rtol=1e-6
    )
    np.testing.assert_allclose(table["motor_cmd"].values[:3, 0], [0.1, 0.101, 0.102])
    np.testing.assert_allclose(table["motor_cmd"].values[0, 1:], [0.2, 0.3, 0.4])
    np.testing.assert_allclose(table["attitude_rad"].values[0], np.radians([2.0, -4.0, 91.5]))
    np.testing.assert_allclose(table["attitude_sp_rad"].values[0], np.radians([1.0, -3.0, 90]))
    # t = 0 at the first timed row (the MODE at 0.5 s); rows 10 ms apart.
    np.testing.assert_allclose(table["collective_cmd"].t_s[:2], [0.5, 0.51])
    assert table.mode_names == ("LOITER",)
    packed = tmp_path / "flight.bin.gz"
    packed.write_bytes(gzip.compress(path.read_bytes()))
    np.testing.assert_array_equal(import_log(packed)["motor_cmd"].values, table["motor_cmd"].values)


def test_dataflash_binary_cut(tmp_path):
    path = tmp_path / "cut.bin"
    data = _bin_log()
    path.write_bytes(data[:-7])
    table = import_log(path)
    assert len(table["collective_cmd"]) == 200 and len(table["attitude_rad"]) == 199
    assert any("not a whole message" in w for w in table.warnings)


def test_dataflash_binary_broken_fmt(tmp_path, capsys):
    path = tmp_path / "broken.bin"
    path.write_bytes(encode_fmt(CTUN, length=30) + _bin_log()[CTUN.length + 3 + 86 :])
    err = cli_error(["analyze", str(path)], capsys)
    assert str(path) in err and "broken FMT for CTUN" in err and "30" in err
    path.write_bytes(_bin_log().replace(b"Qfff", b"QffX", 1))
    err = cli_error(["import", str(path)], capsys)
    assert str(path) in err and "'X'" in err


TEXT_LOG = """FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format
FMT, 130, 35, GPS, BIBcLLeeEe, Status,Time,NSats,HDop,Lat,Lng,RelAlt,Alt,Spd,GCrs
FMT, 4, 25, CTUN, hcefhhhhh, ThrIn,SonAlt,BarAlt,WPAlt,NavThr,AngBst,CRate,ThrOut,DCRate
FMT, 6, 17, PM, BBBHHIhB, RenCnt,RenBlw,FixCnt,NLon,NLoop,MaxT,PMT,I2CErr
FMT, 3, 6, MODE, Mh, Mode,ThrCrs
PARM, FRAME, 1.000000
"""


def _text_log() -> str:
    """CTUN at 10 Hz for 30 s; a GPS fix every 0.2 s from 10 s on; a PM every 10 s."""
    lines = [TEXT_LOG, "MODE, STABILIZE, 0\n"]
    for k in range(300):
        t_s = 0.1 * k
        lines.append(f"CTUN, 0, 0.00, {t_s:.2f}, 0.0, 0, 0, 0, {k}, 0\n")
        if k % 100 == 99:
            lines.append("PM, 0, 0, 0, 3, 1000, 6000, 10, 0\n")
        if k >= 100 and k % 2 == 0:
            lines.append(f"GPS, 3, {500_000_000 + 100 * k}, 6, 1.0, 44.0, -77.0, 1.0, 9.0, 0, 0\n")
    return "".join(lines)


def test_dataflash_text_clock_from_gps_and_pm(tmp_path):
    path = tmp_path / "old.log"
    path.write_text(_text_log())
    table = import_log(path)
    assert table.kind == "ardupilot-text"
    t = table["collective_cmd"].t_s
    # The MODE line, one CTUN period before CTUN 0, is t = 0; GPS timed the CTUN rows from
    # 10 s on, the PM messages and their rate those before.
    np.testing.assert_allclose(t, 0.1 * np.arange(1, 301), atol=1e-6)
    assert table["collective_cmd"].values[7] == pytest.approx(0.007)
    assert table.mode_names == ("STABILIZE",)
    packed = tmp_path / "old.log.gz"
    packed.write_bytes(gzip.compress(path.read_bytes()))
    np.testing.assert_array_equal(import_log(packed)["collective_cmd"].t_s, t)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("CTUN, hcefhhhhh", "CTUN, hcefhhhhX", "unknown format character 'X'"),
        ("4, 25, CTUN", "4, 27, CTUN", "the FMT says 27"),
        ("ThrIn,SonAlt,", "", "9 format characters for 7 columns"),
    ],
)
def test_dataflash_text_broken_fmt(tmp_path, capsys, old, new, message):
    path = tmp_path / "broken.log"
    path.write_text(_text_log().replace(old, new, 1))
    err = cli_error(["analyze", str(path)], capsys)
    assert f"{path} line 3: broken FMT for CTUN" in err and message in err


def _ulog_bytes() -> bytes:
    if REALLOGS is None or not (REALLOGS / "px4/esc_status_log.ulg").is_file():
        pytest.skip("the shared PX4 log (../shared/reallogs) is absent")
    return (REALLOGS / "px4/esc_status_log.ulg").read_bytes()


@pytest.mark.parametrize("keep", [0.002, 0.3, 0.999])
def test_truncated_ulog(tmp_path, capsys, keep):
    data = _ulog_bytes()
    path = tmp_path / "cut.ulg"
    path.write_bytes(data[: int(len(data) * keep)])
    err = cli_error(["analyze", str(path)], capsys)
    assert str(path) in err and "cut" in err


def test_truncated_gzip_and_garbled_ulog(tmp_path, capsys):
    data = _ulog_bytes()
    path = tmp_path / "cut.ulg.gz"
    path.write_bytes(gzip.compress(data)[:100_000])
    err = cli_error(["import", str(path)], capsys)
    assert str(path) in err and "cut or damaged" in err
    for offset, error in ((500, "damaged in its definitions"), (20_000, None)):
        garbled = bytearray(data)
        garbled[offset : offset + 400] = np.random.default_rng(3).bytes(400)
        path = tmp_path / f"garbled{offset}.ulg"
        path.write_bytes(bytes(garbled))
        if error:
            assert error in cli_error(["analyze", str(path)], capsys)
        else:  # pyulog resyncs past damaged data; the import says so
            table = import_log(path)
            assert any("corrupt" in w for w in table.warnings)


def test_unknown_empty_and_missing(tmp_path, capsys):
    path = tmp_path / "noise.bin"
    path.write_bytes(np.random.default_rng(1).bytes(5000))
    err = cli_error(["analyze", str(path)], capsys)
    assert str(path) in err and "not a log format quadgs reads" in err
    empty = tmp_path / "empty.ulg"
    empty.write_bytes(b"")
    assert "empty" in cli_error(["import", str(empty)], capsys)
    assert "no such file" in cli_error(["import", str(tmp_path / "nothere.ulg")], capsys)


BRACKET = (
    "[2024-01-01 00:00:00.0] [0x1] [FlightTag] [0x9] [1] Current time [s], Position x [m], "
    "Position y [m], Position z [m], U control input U1 [N], "
    "Thrust motors normalized QUAD T1 [-], Thrust motors normalized QUAD T2 [-], "
    "Thrust motors normalized HEXA T1 [-], \n"
    "[2024-01-01 00:00:00.0] [0x1] [OtherTag] [0x9] [2] Other time [s], Value [V], \n"
)


def test_bracket_generic_reader(tmp_path):
    rows = [BRACKET]
    for k in (0, 2, 1, 3, 4):  # row 2 is written before row 1 by another thread
        rows.append(
            f"[x] [0x2] [FlightTag] [0x9] [{k + 3}] {0.01 * k}, 0, 0, -{0.1 * k}, "
            f"{20 + k}, 0.4, 0.5, 0, \n"
        )
        rows.append(f"[x] [0x3] [OtherTag] [0x9] [{k + 10}] {0.01 * k}, {k}, \n")
    rows.append("[x] [0x2] [FlightTag] [0x9] [20] 0.05, 0, 0\n")  # cut line
    path = tmp_path / "research.log"
    path.write_text("".join(rows))
    tables = read_bracket_tables(path)
    assert list(tables) == ["FlightTag", "OtherTag"]
    flight = tables["FlightTag"]
    assert flight.values.shape == (5, 8) and flight.skipped == 1
    assert flight.unit("U control input U1") == "N"
    table = import_log(path)
    np.testing.assert_allclose(table["thrust_cmd_n"].values, [20, 21, 22, 23, 24])
    np.testing.assert_allclose(table["position_ned_m"].t_s, [0, 0.01, 0.02, 0.03, 0.04])
    assert table.motor_count == 2 and table.vehicle.frame == "QUAD"
    assert any("out of time order" in w for w in table.warnings)
    assert any("wrong number of cells" in w for w in table.warnings)


def test_bracket_without_header(tmp_path, capsys):
    path = tmp_path / "nohead.log"
    path.write_text("[x] [0x2] [FlightTag] [0x9] [3] 0.1, 0, 0\n")
    err = cli_error(["analyze", str(path)], capsys)
    assert f"{path} line 1" in err and "header row" in err


def test_phases_of_a_known_flight():
    t = np.arange(0.0, 40.0, 0.01)
    height = np.interp(t, [0, 5, 8, 20, 22, 30, 33, 40], [0, 0, 1.0, 1.0, 2.0, 2.0, 0, 0])
    table = FlightTable(
        path="made-up",
        kind="bracket-table",
        series={"height_mocap_m": Series(t, height, "test")},
        vehicle=VehicleFacts(),
        time_origin="0",
    )
    ph = locate_phases(table)
    # Past the 0.15 m margin, traced back along the climb to where it left the floor.
    assert ph.takeoff_s == pytest.approx(5.0, abs=0.2)
    assert ph.landing_s == pytest.approx(32.78, abs=0.1)
    assert [round(a) for a, _ in ph.hovers] == [8, 22]
    assert ph.airborne_s == pytest.approx(27.8, abs=0.2)  # 5.0 s up to 32.8 s down


def test_phases_follow_a_drifting_barometer():
    # On the floor at 0 m, then 10 m up, and back on the floor that now reads -1.5 m: a
    # barometer's drift over the flight must not make the start look airborne.
    t = np.arange(0.0, 120.0, 0.1)
    baro = np.interp(t, [0, 10, 20, 100, 110, 120], [0, 0, 10, 8.5, -1.5, -1.5])
    table = FlightTable(
        path="made-up",
        kind="ardupilot-text",
        series={"height_baro_m": Series(t, baro, "test")},
        vehicle=VehicleFacts(),
        time_origin="0",
    )
    ph = locate_phases(table)
    assert ph.ground_m == pytest.approx((0.0, -1.5), abs=0.05)
    assert ph.takeoff_s == pytest.approx(10.0, abs=0.3)  # the climb's start, not 1 m up
    assert ph.landing_s == pytest.approx(109.0, abs=0.3)


def _position_flight(heights_m: list[float], command: list[float]) -> FlightTable:
    """A made-up log with a position estimate (0.3 m margin) and a motor command, both
    interpolated over the knots at 0, 5, 8, 20, 23, 33, 35 and 40 s."""
    knots = [0, 5, 8, 20, 23, 33, 35, 40]
    t = np.arange(0.0, 40.0, 0.02)
    z = -np.interp(t, knots, heights_m)
    u = np.interp(t, knots, command)
    return FlightTable(
        path="made-up",
        kind="px4-ulog",
        series={
            "position_ned_m": Series(t, np.column_stack([0 * t, 0 * t, z]), "test"),
            "motor_cmd": Series(t, np.column_stack([u] * 4), "test"),
        },
        vehicle=VehicleFacts(),
        time_origin="0",
    )


def test_a_low_hover_before_the_landing_is_flight():
    # Up to 2 m, down to a 10 s hover at 0.2 m (under the position estimate's 0.3 m
    # margin), on the floor at 35 s with the motors still at hover for a second.
    table = _position_flight([0, 0, 2, 2, 0.2, 0.2, 0, 0], [0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0])
    ph = locate_phases(table)
    assert ph.landing_s == pytest.approx(33.5, abs=0.3)  # past 0.15 m until 33.5 s
    # A research stack's motors commanded near hover on the floor after it touched down, 4 cm
    # up by its estimate: not flight.
    table = _position_flight([0, 0, 2, 2, 0.04, 0.04, 0.04, 0.04], [0, 0.5, 0.5, 0.5] + [0.48] * 4)
    assert locate_phases(table).landing_s == pytest.approx(22.9, abs=0.3)


def test_a_range_finder_at_its_top_is_no_height_hold():
    # Climbing to 6 m and back under a sonar that reads no higher than 4 m: flat at 4 m for
    # about 14 s while the vehicle climbs on (ArduPilot's helicopter log: 6.4 m for 13 s).
    t = np.arange(0.0, 30.0, 0.05)
    height = np.minimum(np.interp(t, [0, 5, 10, 20, 25, 30], [0, 0, 6, 6, 0, 0]), 4.0)
    table = FlightTable(
        path="made-up",
        kind="ardupilot-text",
        series={
            "height_range_m": Series(t, height, "CTUN.SonAlt"),
            "motor_cmd": Series(t, np.column_stack([np.where(height > 0, 0.5, 0.0)] * 4), "t"),
        },
        vehicle=VehicleFacts(),
        time_origin="0",
    )
    ph = locate_phases(table)
    assert ph.levels == () and ph.hovers == ()
    assert ph.height_note.startswith("CTUN.SonAlt reads its top, 4.0 m, for 14 s")
