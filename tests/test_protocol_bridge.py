"""``quadgs bridge`` end to end, as a real subprocess: the test plays the vehicle on a pty
master and the station on a zenoh session."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadgs.protocol.downlink import format_basic, format_fields_header
from quadgs.protocol.links import LinkState, ZenohLink
from quadgs.protocol.uplink import Var, encode

ROOT = Path(__file__).resolve().parents[1]


def start_bridge(*args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen(
        [sys.executable, "-m", "quadgs.cli", "bridge", *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def stop(process: subprocess.Popen) -> tuple[int, str]:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
    try:
        _, err = process.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        _, err = process.communicate()
    return process.returncode, err


def wait_until(predicate, timeout_s: float) -> bool:
    """Poll ``predicate`` until it holds or ``timeout_s`` [s] passes."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def test_bridge_carries_both_directions_byte_for_byte(pty_device, zenoh_endpoint):
    bridge = start_bridge(
        "--serial", str(pty_device.path), "--baud", "57600", "--vehicle", "xbee",
        "--listen", zenoh_endpoint,
    )  # fmt: skip
    try:
        with ZenohLink(zenoh_endpoint, "xbee") as station:
            received = []
            station.set_receiver(received.append)
            assert station.wait_for_state(LinkState.UP, 10.0), "bridge never declared the token"
            info = station.info(timeout_s=2.0)
            assert info is not None
            assert info["source"] == "serial" and info["firmware"] == "unknown"
            assert info["baud"] == 57600

            commands = encode(Var.ROLL, 100) + encode(Var.PITCH, 150) + encode(Var.HEIGHT, 254)
            station.send(commands)
            assert pty_device.read_exactly(len(commands), timeout_s=3.0) == commands

            downlink = format_fields_header() + format_basic(0.51, -0.03) + bytes(range(256))
            pty_device.write(downlink)
            assert wait_until(lambda: len(b"".join(received)) >= len(downlink), 3.0)
            assert b"".join(received) == downlink

            pty_device.unplug()  # the cable is pulled: the station sees the vehicle go
            assert station.wait_for_state(LinkState.DOWN, 2.0)
            pty_device.plug()
            assert station.wait_for_state(LinkState.UP, 3.0)
            station.send(encode(Var.MOTORS, 0))
            assert pty_device.read_exactly(3, timeout_s=3.0) == encode(Var.MOTORS, 0)
    finally:
        code, err = stop(bridge)
    assert code == 0, err
    # The bridge told its operator each change of the serial link, in order: up, unplugged,
    # plugged back in, and closed when it was stopped.
    said = re.findall(rf"^quadgs bridge: {re.escape(str(pty_device.path))} (\w+)$", err, re.M)
    changes = [state for state in said if state != "connecting"]
    assert changes == ["up", "down", "up", "down"], err


def test_bridge_on_a_port_in_use_says_so_in_one_line(pty_device, zenoh_sessions, zenoh_endpoint):
    zenoh_sessions(listen=zenoh_endpoint)
    bridge = start_bridge("--serial", str(pty_device.path), "--listen", zenoh_endpoint)
    code, err = stop_after_exit(bridge)
    assert code == 2
    assert (
        err.strip() == f"quadgs bridge: cannot listen on {zenoh_endpoint}: address already in use"
    )


def stop_after_exit(process: subprocess.Popen) -> tuple[int, str]:
    try:
        _, err = process.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        process.kill()
        pytest.fail("the bridge kept running on a port in use")
    return process.returncode, err


def test_bridge_refuses_a_bad_baud_rate_in_one_line(capsys):
    from quadgs.cli import main

    assert main(["bridge", "--serial", "/dev/null", "--baud", "0"]) == 2
    assert capsys.readouterr().err.strip() == (
        "quadgs bridge: baud rate must be a positive integer, got 0"
    )


def test_a_frozen_bridge_is_down_after_its_1_s_lease_and_back_when_it_runs(
    pty_device, zenoh_endpoint
):
    bridge = start_bridge("--serial", str(pty_device.path), "--listen", zenoh_endpoint)
    try:
        with ZenohLink(zenoh_endpoint, "sim") as station:
            assert station.wait_for_state(LinkState.UP, 10.0)
            bridge.send_signal(signal.SIGSTOP)  # the bridge's host hangs
            t0 = time.monotonic()
            try:
                assert station.wait_for_state(LinkState.DOWN, 5.0)
                down_s = time.monotonic() - t0
            finally:
                bridge.send_signal(signal.SIGCONT)
            assert down_s < 3.0  # the lease is 1 s (zenoh's default would be 10 s)
            assert station.wait_for_state(LinkState.UP, 5.0)
    finally:
        code, err = stop(bridge)
    assert code == 0, err


def test_bridge_refuses_a_vehicle_id_that_cannot_be_a_key(capsys):
    from quadgs.cli import main

    assert main(["bridge", "--serial", "/dev/null", "--vehicle", "a/b"]) == 2
    assert "vehicle id 'a/b' must be letters" in capsys.readouterr().err


def test_only_an_authenticated_station_reaches_the_device(pty_device, zenoh_endpoint):
    import json

    import zenoh

    bridge = start_bridge("--serial", str(pty_device.path), "--listen", zenoh_endpoint)
    try:
        with ZenohLink(zenoh_endpoint, "sim") as station:
            assert station.wait_for_state(LinkState.UP, 10.0)
            bare = zenoh.Config()  # knows the endpoint and the keys, not the credentials
            bare.insert_json5("connect/endpoints", json.dumps([zenoh_endpoint]))
            bare.insert_json5("listen/endpoints", "[]")
            bare.insert_json5("scouting/multicast/enabled", "false")
            with zenoh.open(bare) as intruder:
                publisher = intruder.declare_publisher("quad/sim/uplink")
                for _ in range(10):
                    publisher.put(encode(Var.MOTORS, 1))
                assert pty_device.read_exactly(3, timeout_s=1.0) == b""
            station.send(encode(Var.MOTORS, 0))  # the same bridge, the same moment: carried
            assert pty_device.read_exactly(3, timeout_s=3.0) == encode(Var.MOTORS, 0)
    finally:
        code, err = stop(bridge)
    assert code == 0, err
