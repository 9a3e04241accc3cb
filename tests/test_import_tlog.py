"""MAVLink telemetry logs (.tlog) through `quadgs import` and `quadgs analyze`: a flight
written with pymavlink (tests/tlog_support.py) is read back channel by channel, on the
vehicle's own clock, with the ground station's messages, repeated frames and noise left out;
a vehicle that is no multirotor is described, not judged."""

from __future__ import annotations

import struct
import subprocess
import sys

import numpy as np
import pytest
from import_support import cli_error
from pymavlink.dialects.v20 import all as mavlink
from tlog_support import G_MPS2, HOVER_CMD, LANDING_S, RATE_HZ, TAKEOFF_S, write_tlog

from quadgs.analyzer.core import analyze
from quadgs.cli import main
from quadgs.importers.detect import import_log, sniff


@pytest.fixture(scope="module")
def tlog(tmp_path_factory):
    return write_tlog(tmp_path_factory.mktemp("tlog") / "flight.tlog")


def test_channels_come_back_on_the_vehicles_clock(tlog):
    assert sniff(tlog) == "mavlink-tlog"
    table = import_log(tlog)
    assert table.kind == "mavlink-tlog" and table.motor_count == 4
    assert "system 1, component 1" in table.time_origin  # not the station's 255
    att = table["attitude_rad"]
    # Received in half-second bursts, sampled at 10 Hz by the vehicle's clock.
    assert att.rate_hz == pytest.approx(RATE_HZ, rel=0.01)
    assert np.all(np.diff(att.t_s) > 0)
    cmd = table["motor_cmd"]
    assert cmd.values.shape[1] == 4 and "MOT_PWM_MIN..MOT_PWM_MAX" in cmd.source
    hover = (cmd.t_s > 15) & (cmd.t_s < 25)
    assert np.allclose(cmd.values[hover], HOVER_CMD, atol=0.002)
    acc = table["accel_mps2"].values
    assert np.median(acc[:, 2]) == pytest.approx(-G_MPS2, abs=0.02)
    assert table["battery_v"].values[0] == pytest.approx(16.4, abs=0.01)
    assert table["battery_a"].values[0] == pytest.approx(15.0)
    armed = table["armed"]
    assert not armed.values[0] and armed.values[len(armed) // 2] and not armed.values[-1]
    said = " ".join(table.warnings)
    assert "2 frames were logged twice" in said and "bytes of the telemetry were no MAVLink" in said
    # The repeated frames are gone: one sample per boot time.
    assert len(np.unique(cmd.t_s)) == len(cmd.t_s)
    assert table.vehicle.motor_position_m is not None  # FRAME_CLASS 1, FRAME_TYPE 1: quad X
    assert table["position_ned_m"].t_s[0] == pytest.approx(0.0, abs=1e-6)
    assert table.time_origin.endswith("the vehicle's own clock on the station's)")


def test_analyze_locates_a_healthy_flight_and_finds_nothing(tlog):
    result = analyze(tlog)
    flight = next(line for line in result.context if line.startswith("Flight"))
    assert "from position_ned_m" in flight
    t_up = float(flight.split("take-off at ")[1].split(" s")[0])
    t_down = float(flight.split("landing at ")[1].split(" s")[0])
    assert t_up == pytest.approx(TAKEOFF_S + 0.5, abs=1.0)
    assert t_down == pytest.approx(LANDING_S - 0.5, abs=1.0)
    assert not result.findings


def test_a_fixed_wing_is_described_not_judged(tmp_path):
    path = write_tlog(tmp_path / "plane.tlog", mav_type=mavlink.MAV_TYPE_FIXED_WING)
    table = import_log(path)
    assert table.vehicle.not_multirotor == "a fixed wing aircraft (HEARTBEAT type 1)"
    assert "motor_cmd" not in table
    result = analyze(path)
    assert not result.findings
    assert any("fixed wing aircraft" in w for w in result.read_warnings)


def test_cli_imports_and_refuses_in_one_line(tlog, tmp_path, capsys):
    out = tmp_path / "flight.csv"
    assert main(["import", str(tlog), "--out", str(out)]) == 0
    assert out.stat().st_size > 0
    station = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    station_only = tmp_path / "gcs.tlog"
    beat = station.heartbeat_encode(6, 8, 0, 0, 0)
    station_only.write_bytes(
        b"".join(
            struct.pack(">Q", 1_700_000_000_000_000 + k) + beat.pack(station) for k in range(3)
        )
    )
    line = cli_error(["import", str(station_only)], capsys)
    assert "gcs.tlog: no vehicle's HEARTBEAT" in line


def test_a_reader_that_goes_away_is_no_internal_error(tlog):
    # `quadgs import LOG | head -1`: the pipe is closed before the table is written.
    code = "import sys; from quadgs.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "import", str(tlog)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert "internal error" not in err and "Traceback" not in err
