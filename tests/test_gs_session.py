"""``quadgs --zenoh`` and ``quadgs --serial`` assembled as the command line does (no browser)."""

from __future__ import annotations

import argparse
import time
import urllib.request

import pytest

from quadgs.cli.dashboard import add_arguments
from quadgs.groundstation.session import open_session
from quadgs.protocol.downlink import format_basic
from quadgs.simulator.service import VehicleService
from tests.gs_support import free_port


def dashboard_args(*flags: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(["--port", str(free_port()), *flags])


def wait_for(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def test_a_remote_vehicle_says_its_firmware_and_its_truth_reaches_the_station(zenoh_endpoint):
    service = VehicleService(vehicle_id="far", listen=zenoh_endpoint, firmware="thesis")
    service.start()
    try:
        args = dashboard_args("--zenoh", zenoh_endpoint, "--vehicle", "far")
        with open_session(args) as session:
            station = session.station
            assert station.config.firmware == "thesis"  # from the vehicle's info
            assert session.dashboard.truth
            with urllib.request.urlopen(session.dashboard.url, timeout=10) as reply:
                assert reply.status == 200
            # The thesis vehicle calibrates for a minute before any telemetry; its truth
            # flows from power-on and lands beside the rows once they come.
            assert wait_for(lambda: station.status().link_state == "UP", 10.0)
            assert wait_for(lambda: station.latest_truth()["true_h"] > 0.0, 5.0)
            fleet = session.dashboard.fleet  # the Fleet tab's source: what the session reaches
            assert wait_for(lambda: [(r.vehicle_id, r.firmware) for r in fleet.rows()]
                            == [("far", "thesis")], 5.0)  # fmt: skip
            assert "firmware thesis" in session.description
    finally:
        service.stop()


def test_a_serial_vehicle_on_a_pty_flies_without_truth(pty_device):
    args = dashboard_args("--serial", str(pty_device.path), "--baud", "9600")
    with open_session(args) as session:
        station = session.station
        assert station.config.baud == 9600 and not session.dashboard.truth
        assert wait_for(lambda: station.status().link_state == "UP", 5.0)
        pty_device.write(format_basic(0.42, -0.01))
        assert wait_for(lambda: station.status().lines == 1, 5.0)
        status = station.status()
        assert status.profile == "basic" and status.baud == 9600
        assert station.window(5.0)["z"][-1] == pytest.approx(0.42)
        assert all(v != v for v in station.latest_truth().values())  # NaN: no truth here
