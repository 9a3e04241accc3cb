"""The MAVLink endpoint against real clients: pymavlink as a ground station, and MAVProxy.

One simulated v2 vehicle (zenoh on loopback) serves the module; each test flies it through
its own station and endpoint. What the vehicle did is read from its own telemetry (the
station's ring of downlink lines), not from what the endpoint says about it.
"""

from __future__ import annotations

import math
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from quadgs.groundstation.control import ControlArbiter, gcs_id
from quadgs.groundstation.session import open_session
from quadgs.groundstation.station import Station, StationConfig
from quadgs.mavlink.endpoint import MavlinkEndpoint
from quadgs.mavlink.incoming import GCS_TIMEOUT_S
from quadgs.mavlink.signing import signing_key
from quadgs.protocol.links import open_link
from quadgs.simulator.service import VehicleService
from tests.conftest import free_tcp_port
from tests.mavlink_support import Gcs, free_udp_port, wait_for

VEHICLE = "mav"
BOOT_S = 20.0  # v2 calibrates about 8 s before its first line


@pytest.fixture(scope="module")
def config_home(tmp_path_factory):
    home = tmp_path_factory.mktemp("mavlink") / "config-home"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("XDG_CONFIG_HOME", str(home))
        yield home


@pytest.fixture
def private_config_home(config_home):
    """The module's vehicle outlives a test: its credentials are the module's (conftest's
    would be new for each test, and the station would not be let in)."""
    return config_home


@pytest.fixture(scope="module")
def vehicle(config_home):
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    service = VehicleService(vehicle_id=VEHICLE, listen=endpoint, firmware="v2")
    service.start()
    try:
        yield endpoint
    finally:
        service.stop()


@pytest.fixture
def station(vehicle):
    link = open_link(f"zenoh://{vehicle}?vehicle={VEHICLE}")
    station = Station(link, StationConfig(firmware="v2", source="zenoh", vehicle_id=VEHICLE))
    station.start()
    try:
        assert wait_for(lambda: station.status().profile == "full", BOOT_S)
        # each test starts from a vehicle on the floor, disarmed, whatever the last one left
        station.kill()
        assert wait_for(lambda: latest(station, "armed") == 0.0, 5.0)
        yield station
    finally:
        station.close()


def latest(station: Station, column: str) -> float:
    values = station.window(1.0)[column]
    return float(values[-1]) if len(values) else math.nan


def fly(gcs: Gcs, seconds: float, **sticks: int) -> None:
    """MANUAL_CONTROL at 20 Hz for ``seconds``."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        gcs.manual(**sticks)
        time.sleep(0.05)


def test_pymavlink_arms_climbs_rolls_and_kills(station):
    port = free_udp_port()
    gcs = Gcs(f"udpin:127.0.0.1:{port}")
    arbiter = ControlArbiter()
    try:
        with MavlinkEndpoint(station, arbiter, f"udpout:127.0.0.1:{port}"):
            assert wait_for(lambda: "ATTITUDE" in gcs.last and "SYS_STATUS" in gcs.last, 5.0)
            assert gcs.armed() is False
            gcs.arm()
            assert wait_for(lambda: gcs.acks, 3.0)
            assert gcs.acks[-1].result == 0  # MAV_RESULT_ACCEPTED
            assert arbiter.holder == gcs_id(255)  # the first to command took control
            assert wait_for(lambda: latest(station, "armed") == 1.0, 3.0)
            assert wait_for(lambda: gcs.armed(), 3.0)  # its HEARTBEAT says so too

            fly(gcs, 1.5, z=1000)  # full climb rate
            assert latest(station, "z_ref") > 0.4
            assert wait_for(lambda: latest(station, "z") > 0.15, 3.0)
            assert -gcs.last["LOCAL_POSITION_NED"].z > 0.1

            fly(gcs, 0.5, y=1000, z=500)  # full right roll, height held
            assert latest(station, "phi_ref") == pytest.approx(math.radians(10), abs=0.01)
            z_ref = latest(station, "z_ref")
            fly(gcs, 0.5, y=1000, z=500)
            assert latest(station, "z_ref") == pytest.approx(z_ref, abs=0.02)
            assert wait_for(lambda: latest(station, "phi") > math.radians(3), 2.0)

            n = len(gcs.acks)
            gcs.arm(arm=False, force=True)  # forced disarm = KILL
            assert wait_for(lambda: len(gcs.acks) > n, 3.0) and gcs.acks[-1].result == 0
            pwm = ("pwm1", "pwm2", "pwm3", "pwm4")
            assert wait_for(
                lambda: (
                    latest(station, "armed") == 0.0 and all(latest(station, p) == 0 for p in pwm)
                ),
                2.0,
            )
            assert wait_for(lambda: gcs.armed() is False, 3.0)
    finally:
        gcs.close()


def test_a_second_ground_station_a_flood_and_lost_heartbeats(station):
    port = free_udp_port()
    url = f"udpout:127.0.0.1:{port}"
    pilot, rival = Gcs(url, 255), Gcs(url, 254)  # one endpoint, two ground stations
    arbiter = ControlArbiter()
    try:
        with MavlinkEndpoint(station, arbiter, f"udpin:127.0.0.1:{port}") as endpoint:
            # udpin: the endpoint answers whoever spoke (their heartbeats)
            for gcs in (pilot, rival):
                assert wait_for(lambda g=gcs: "HEARTBEAT" in g.last, 5.0)
            pilot.manual(z=500)  # the first to command takes control
            assert wait_for(lambda: arbiter.holder == gcs_id(255), 2.0)

            rival.arm()
            assert wait_for(lambda: rival.acks, 3.0)
            assert rival.acks[-1].result == 2  # MAV_RESULT_DENIED
            assert wait_for(lambda: any("holds control" in t for t in rival.texts), 2.0), (
                rival.texts
            )
            for _ in range(200):  # a flood of pilot input from the one not in control
                rival.manual(y=1000, z=1000)
            # garbage, a truncated frame, an unknown message, out-of-range sticks
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                for junk in (b"\xfd\x09\x00\x00\x00\xff" * 50, bytes(range(256)) * 4):
                    for _ in range(50):
                        sock.sendto(junk, ("127.0.0.1", port))
            assert wait_for(lambda: endpoint.ignored["bad MAVLink data"] > 0, 5.0)
            for _ in range(100):  # paced: a burst beyond the socket's buffer is the kernel's
                pilot.send(lambda mav: mav.param_request_list_send(1, 1))
                pilot.manual(x=4000, z=500)
                time.sleep(0.002)
            assert wait_for(
                lambda: endpoint.ignored["MANUAL_CONTROL axis out of range"] >= 95, 5.0
            ), endpoint.ignored
            assert station.sticks.roll_ref_rad == 0.0 and station.sticks.height_ref_m == 0.0
            assert arbiter.holder == gcs_id(255)
            logged = [text for _, text in station.messages if "MAVLink:" in text]
            assert len(logged) == len(set(logged))  # each reason once, not per message
            assert any("out of range" in text for text in logged)
            # the link still works: a valid command after the flood is answered
            n = len(pilot.acks)
            pilot.arm()
            assert wait_for(lambda: len(pilot.acks) > n, 3.0) and pilot.acks[-1].result == 0
            assert wait_for(lambda: latest(station, "armed") == 1.0, 3.0)

            pilot.beating = False  # the pilot's ground station goes quiet: like a closed tab
            assert wait_for(lambda: arbiter.holder is None, GCS_TIMEOUT_S + 2.0)
            assert wait_for(lambda: not station.status().streaming, 2.0)
            assert any("stopped sending heartbeats" in text for _, text in station.messages)
            rival.arm(arm=False, force=True)  # KILL from anyone
            assert wait_for(lambda: latest(station, "armed") == 0.0, 3.0)
    finally:
        pilot.close()
        rival.close()


def test_a_ground_station_back_after_the_failsafe_landed_arms_again(station):
    # The ground station climbs, then goes quiet mid-flight: the station lets the vehicle go,
    # its failsafe lands it and the landing cut stops the motors (the failsafe stays latched).
    port = free_udp_port()
    gcs = Gcs(f"udpin:127.0.0.1:{port}")
    arbiter = ControlArbiter()
    pwm = ("pwm1", "pwm2", "pwm3", "pwm4")

    def stopped() -> bool:
        return latest(station, "armed") == 0.0 and all(latest(station, p) == 0 for p in pwm)

    try:
        with MavlinkEndpoint(station, arbiter, f"udpout:127.0.0.1:{port}"):
            assert wait_for(lambda: "HEARTBEAT" in gcs.last, 5.0)
            gcs.arm()
            assert wait_for(lambda: latest(station, "armed") == 1.0, 5.0)
            fly(gcs, 1.0, z=1000)
            assert latest(station, "z_ref") > 0.2
            gcs.beating = False
            assert wait_for(lambda: arbiter.holder is None, GCS_TIMEOUT_S + 5.0)
            assert wait_for(stopped, 20.0), "the failsafe did not land the vehicle"
            # Back: heartbeats again, the height stick held down (the held height comes down
            # at the climb rate), and ARM arms: the station sends KILL first, then ARM.
            gcs.beating = True
            deadline = time.monotonic() + 10.0
            while station.sticks.height_ref_m > 0.0 and time.monotonic() < deadline:
                fly(gcs, 0.1, z=0)
            n = len(gcs.acks)
            gcs.arm()
            assert wait_for(lambda: len(gcs.acks) > n, 5.0) and gcs.acks[-1].result == 0, gcs.texts
            assert wait_for(lambda: latest(station, "armed") == 1.0, 5.0), (
                "ARM from the returned ground station did not arm after the failsafe landing"
            )
            gcs.arm(arm=False, force=True)
            assert wait_for(stopped, 5.0)
    finally:
        gcs.close()


def test_with_a_key_only_signed_commands_act(station):
    key = signing_key("correct horse battery staple")
    port = free_udp_port()
    url = f"udpin:127.0.0.1:{port}"
    unsigned, signed = Gcs(url, 250), None
    try:
        with MavlinkEndpoint(station, ControlArbiter(), f"udpout:127.0.0.1:{port}", key) as ep:
            assert wait_for(lambda: "HEARTBEAT" in unsigned.last, 5.0)
            # what the vehicle sends is signed (incompat flag MAVLINK_IFLAG_SIGNED)
            assert unsigned.last["HEARTBEAT"].get_msgbuf()[2] & 0x01
            unsigned.arm()
            assert wait_for(lambda: ep.ignored["unsigned or wrongly signed message refused"], 3)
            assert not unsigned.acks and latest(station, "armed") == 0.0
            unsigned.close()
            signed = Gcs(url, 251, key)
            # udpin: it can answer only once the vehicle has spoken to it
            assert wait_for(lambda: "HEARTBEAT" in signed.last, 5.0)
            signed.arm()
            assert wait_for(lambda: signed.acks, 5.0) and signed.acks[-1].result == 0
            assert wait_for(lambda: latest(station, "armed") == 1.0, 3.0)
            signed.arm(arm=False, force=True)
            assert wait_for(lambda: latest(station, "armed") == 0.0, 3.0)
    finally:
        unsigned.close()
        if signed is not None:
            signed.close()


MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))


@pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed (pip install mavproxy)")
def test_mavproxy_detects_the_vehicle_and_arms_it(station, tmp_path):
    port = free_udp_port()
    with MavlinkEndpoint(station, ControlArbiter(), f"udpout:127.0.0.1:{port}"):
        proc = subprocess.Popen(
            [
                sys.executable,
                MAVPROXY,
                f"--master=udpin:127.0.0.1:{port}",
                "--non-interactive",
                "--no-state",
                "--cmd=repeat add 1 arm throttle",
            ],
            cwd=tmp_path,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
        reader.start()
        try:
            assert wait_for(lambda: latest(station, "armed") == 1.0, 30.0)
            # MAVProxy got the ACK of its arm, or saw the vehicle armed in a HEARTBEAT
            assert wait_for(
                lambda: any("ARM_DISARM: ACCEPTED" in x or x.strip() == "ARMED" for x in lines),
                10.0,
            ), "".join(lines)
            assert any("Detected vehicle 1:1" in x for x in lines)
        finally:
            proc.terminate()
            proc.wait(timeout=20)
            reader.join(timeout=5)
        station.kill()
        assert wait_for(lambda: latest(station, "armed") == 0.0, 3.0)


def test_the_dashboard_and_a_ground_station_share_one_pilot(vehicle):
    from tests.test_gs_session import dashboard_args

    port = free_udp_port()
    args = dashboard_args("--zenoh", vehicle, "--vehicle", VEHICLE)
    args.mavlink = f"udpout:127.0.0.1:{port}"
    gcs = Gcs(f"udpin:127.0.0.1:{port}", 253)
    try:
        with open_session(args) as session:
            assert "MAVLink system 1 on udpout:127.0.0.1" in session.description
            station = session.station
            assert wait_for(lambda: station.status().profile == "full", BOOT_S)
            assert wait_for(lambda: "HEARTBEAT" in gcs.last, 5.0)
            gcs.arm()
            assert wait_for(lambda: gcs.acks, 5.0) and gcs.acks[-1].result == 0
            assert session.dashboard.arbiter.holder == gcs_id(253)  # the page's own arbiter
            assert wait_for(lambda: latest(station, "armed") == 1.0, 5.0), list(station.messages)
            gcs.arm(arm=False, force=True)
            assert wait_for(lambda: latest(station, "armed") == 0.0, 3.0)
    finally:
        gcs.close()


@pytest.mark.parametrize(
    "argv",
    [
        ["mavlink", "--zenoh", "tcp/127.0.0.1:9", "--out", "udpin:0.0.0.0:14550"],
        ["--mavlink", "udpout:192.168.4.2:14550"],
        ["--mavlink", "bogus:1"],
        ["mavlink", "--zenoh", "tcp/127.0.0.1:9", "--mavlink-key-file", "/nonexistent/key"],
    ],
)
def test_the_command_line_refuses_in_one_line(argv, capsys, monkeypatch):
    from quadgs.cli import main

    monkeypatch.delenv("QUADGS_MAVLINK_KEY", raising=False)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "MAVLink" in err
