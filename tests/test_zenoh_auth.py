"""Authenticated zenoh against a real ``quadgs vehicle`` process (issue 17, item 1).

One vehicle process serves the module (it takes about 4 s to start); the tests that must
*not* move it run first, the third-party client that flies it runs last, sending the very
packets the refused clients sent. Credentials live in this module's own XDG_CONFIG_HOME.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from quadgs.protocol.downlink import FullTelemetry, TelemetryDecoder, format_full
from quadgs.protocol.errors import LinkError
from quadgs.protocol.links import LinkState, ZenohLink
from quadgs.protocol.links.zenoh_keys import zenoh_config
from quadgs.protocol.links.zenoh_trust import load_trust
from quadgs.protocol.uplink import Var, encode, height_ref_to_value
from tests.conftest import free_tcp_port

ROOT = Path(__file__).resolve().parents[1]
#: What a client sends to fly: stick down, ARM, then h_ref = 0.5 m.
FLY = encode(Var.HEIGHT, 254) + encode(Var.MOTORS, 1) + encode(Var.HEIGHT, height_ref_to_value(0.5))
#: A well-formed full-profile line no real vehicle sends (every field 4242).
FORGED = format_full([4242.0] * 21)

# A third-party tool: nothing but zenoh and the file quadgs zenoh-config printed.
THIRD_PARTY = r"""
import json, sys, threading, time
import zenoh

config = zenoh.Config.from_file(sys.argv[1])
fly = bytes.fromhex(sys.argv[2])
lock, truth = threading.Lock(), []
with zenoh.open(config) as session:
    def on_truth(sample):
        with lock:
            truth.append(json.loads(sample.payload.to_bytes()))
    session.declare_subscriber("quad/sim/truth", on_truth)
    uplink = session.declare_publisher("quad/sim/uplink")
    deadline = time.monotonic() + 10
    while not uplink.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.01)
    start = time.monotonic()
    uplink.put(fly)
    armed_s = max_h = None
    while time.monotonic() - start < 20:
        time.sleep(0.05)
        uplink.put(fly[-3:])  # the height packet again: the v2 failsafe wants one a second
        with lock:
            last = truth[-1] if truth else {}
        if armed_s is None and last.get("omega1", 0) > 0:
            armed_s = time.monotonic() - start
        max_h = max(max_h or 0.0, last.get("h", 0.0))
        if max_h > 0.25:
            break
    with lock:
        flying_omega = truth[-1]["omega1"]
    uplink.put(bytes([255, 4, 0]))  # KILL
    stopped = False
    deadline = time.monotonic() + 5
    while not stopped and time.monotonic() < deadline:
        time.sleep(0.05)
        with lock:
            stopped = truth[-1]["omega1"] < 0.05 * flying_omega  # the rotors spin down
    print(json.dumps({"armed_s": armed_s, "max_h": max_h, "stopped": stopped,
                      "quadgs_imported": "quadgs" in sys.modules}))
"""


@pytest.fixture(scope="module")
def config_home(tmp_path_factory):
    home = tmp_path_factory.mktemp("auth") / "config-home"
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("XDG_CONFIG_HOME", str(home))
        yield home


@pytest.fixture
def private_config_home(config_home):
    """This module's credentials for every test (conftest's would be new for each)."""
    return config_home


@pytest.fixture(scope="module")
def vehicle(config_home):
    """A ``quadgs vehicle`` process on a free loopback port: its endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    process = subprocess.Popen(
        [sys.executable, "-m", "quadgs.cli", "vehicle", "--listen", endpoint],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        for _ in range(20):  # zenoh may warn before the vehicle says where it listens
            line = process.stderr.readline()
            if not line or "listening on" in line:
                break
        assert "listening on" in line, "the vehicle process did not start"
        yield endpoint
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.communicate()


def zenoh_config_file(tmp_path: Path, role: str, endpoint: str) -> Path:
    """What ``quadgs zenoh-config --role ROLE --connect ENDPOINT`` prints, in a file."""
    done = subprocess.run(
        [sys.executable, "-m", "quadgs.cli", "zenoh-config", "--role", role, "--connect", endpoint],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    path = tmp_path / f"{role}.json5"
    path.write_text(done.stdout)
    return path


def bare_config(endpoint: str, mode: str) -> zenoh.Config:
    """A zenoh session that knows nothing but the endpoint (zenoh's defaults otherwise)."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


class Watcher:
    """An authenticated station session that keeps what the vehicle's keys carry."""

    def __init__(self, endpoint: str, key: str) -> None:
        self.session = zenoh.open(zenoh_config(connect=endpoint, role="station"))
        self.samples: list[bytes] = []
        self._lock = threading.Lock()
        self.session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.samples.append(sample.payload.to_bytes())

    def count(self) -> int:
        with self._lock:
            return len(self.samples)

    def truths(self) -> list[dict]:
        with self._lock:
            return [json.loads(s) for s in self.samples]

    def close(self) -> None:
        self.session.close()


def wait_until(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def put_for(session: zenoh.Session, key: str, data: bytes, seconds: float) -> None:
    """Put ``data`` on ``key`` every 50 ms for ``seconds`` [s] (as a persistent attacker)."""
    publisher = session.declare_publisher(key)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        publisher.put(data)
        time.sleep(0.05)
    publisher.undeclare()


def test_credentials_are_made_once_and_private(config_home, vehicle):
    users = config_home / "quadgs" / "zenoh-users"
    assert users.stat().st_mode & 0o777 == 0o600
    assert (config_home / "quadgs").stat().st_mode & 0o777 == 0o700
    assert load_trust().users_file == users  # the same file the vehicle process made
    users.chmod(0o644)
    try:
        with pytest.raises(LinkError, match="can be read by others"):
            load_trust()
    finally:
        users.chmod(0o600)


def test_an_unauthenticated_client_gets_nothing_and_cannot_arm(vehicle):
    with pytest.raises(zenoh.ZError):  # a client's open() needs the vehicle to admit it
        zenoh.open(bare_config(vehicle, "client"))
    truth = Watcher(vehicle, "quad/sim/truth")
    try:
        assert wait_until(lambda: truth.count() > 10, 10.0)
        with zenoh.open(bare_config(vehicle, "peer")) as intruder:  # a peer's open() returns
            seen: list[str] = []
            intruder.declare_subscriber("**", lambda s: seen.append(str(s.key_expr)))
            put_for(intruder, "quad/sim/uplink", FLY, 1.5)
            assert set(seen) == {"quad/sim/uplink"}  # its own puts only: no vehicle key leaks
        rotors = [t["omega1"] for t in truth.truths()]
    finally:
        truth.close()
    assert max(rotors) == 0.0


def test_forged_telemetry_never_reaches_the_station(vehicle, tmp_path):
    station_file = zenoh_config_file(tmp_path, "station", vehicle)
    decoder, lines, raw = TelemetryDecoder(), [], bytearray()

    def on_bytes(data: bytes) -> None:
        raw.extend(data)
        lines.extend(p for p in decoder.feed(data) if isinstance(p, FullTelemetry))

    with ZenohLink(vehicle, "sim") as link:
        link.set_receiver(on_bytes)
        assert link.wait_for_state(LinkState.UP, 10.0)
        link.send(encode(Var.PROFILE, 1))  # the full profile, as the forged line
        assert wait_until(lambda: len(lines) > 5, 5.0)
        forgers = [
            zenoh.open(bare_config(vehicle, "peer")),
            zenoh.open(zenoh.Config.from_file(str(station_file))),  # denied by rule
        ]
        try:
            for forger in forgers:
                put_for(forger, "quad/sim/downlink", FORGED, 1.0)
        finally:
            for forger in forgers:
                forger.close()
        real = len(lines)
    assert real > 50  # the vehicle's own lines kept coming
    assert FORGED not in bytes(raw)
    assert not any(line.values["t_ms"] == 4242 for line in lines)


def test_a_vehicle_role_client_cannot_send_uplink(vehicle, tmp_path):
    vehicle_file = zenoh_config_file(tmp_path, "vehicle", vehicle)
    truth = Watcher(vehicle, "quad/sim/truth")
    try:
        assert wait_until(lambda: truth.count() > 10, 10.0)
        # It is admitted (a client's open() fails otherwise), then refused by rule.
        with zenoh.open(zenoh.Config.from_file(str(vehicle_file))) as impostor:
            put_for(impostor, "quad/sim/uplink", FLY, 1.5)
        rotors = [t["omega1"] for t in truth.truths()]
    finally:
        truth.close()
    assert max(rotors) == 0.0


def test_a_third_party_client_with_quadgs_zenoh_config_arms_flies_and_kills(vehicle, tmp_path):
    station_file = zenoh_config_file(tmp_path, "station", vehicle)
    done = subprocess.run(
        [sys.executable, "-I", "-c", THIRD_PARTY, str(station_file), FLY.hex()],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["quadgs_imported"] is False
    assert result["armed_s"] is not None and result["armed_s"] < 1.0
    assert result["max_h"] > 0.25  # it took off (a lower bar keeps the test short)
    assert result["stopped"]


def test_zenoh_config_refuses_plain_tcp_to_another_host_in_one_line():
    done = subprocess.run(
        [sys.executable, "-m", "quadgs.cli", "zenoh-config", "--role", "station",
         "--connect", "tcp/192.0.2.7:7447"],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=60,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "quadgs zenoh-config: zenoh endpoint tcp/192.0.2.7:7447 leaves this host unencrypted: "
        "use tls/192.0.2.7:7447 (quadgs's certificates are made on first use)"
    )
