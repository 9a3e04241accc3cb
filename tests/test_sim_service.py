"""The live vehicle on zenoh: real sessions on loopback, an independent client, real time."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from quadgs.protocol.downlink import FullTelemetry, LineSplitter, TelemetryParser
from quadgs.protocol.errors import LinkError
from quadgs.protocol.links.zenoh_keys import zenoh_config
from quadgs.protocol.uplink import encode
from quadgs.simulator.service import ServiceError, VehicleService

ROOT = Path(__file__).resolve().parents[1]
TRUTH_KEYS = {"t", "x", "y", "h", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"}
TRUTH_KEYS |= {f"omega{i}" for i in range(1, 5)}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Client:
    """An independent station-side zenoh session (authenticated as a station) collecting a
    vehicle's keys."""

    def __init__(self, endpoint: str, vehicle: str = "sim") -> None:
        self.session = zenoh.open(zenoh_config(connect=endpoint, role="station"))
        self.vehicle = vehicle
        self.downlink = bytearray()
        self.truth: list[dict] = []
        self.lock = threading.Lock()
        self.alive_events: list[str] = []
        self.subs = [
            self.session.declare_subscriber(f"quad/{vehicle}/downlink", self._on_down),
            self.session.declare_subscriber(f"quad/{vehicle}/truth", self._on_truth),
            self.session.liveliness().declare_subscriber(f"quad/{vehicle}/alive", self._on_alive),
        ]
        self.uplink = self.session.declare_publisher(f"quad/{vehicle}/uplink")

    def _on_down(self, sample) -> None:
        with self.lock:
            self.downlink += sample.payload.to_bytes()

    def _on_truth(self, sample) -> None:
        with self.lock:
            self.truth.append(json.loads(sample.payload.to_string()))

    def _on_alive(self, sample) -> None:
        self.alive_events.append(str(sample.kind))

    def wait_for(self, predicate, timeout_s: float = 5.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if predicate():
                    return True
            time.sleep(0.01)
        return False

    def wait_until_matched(self) -> None:
        # The first put right after a subscriber appears can be lost: wait for it.
        assert self.wait_for(lambda: self.uplink.matching_status.matching)

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()
        self.uplink.undeclare()
        self.session.close()


@pytest.fixture
def endpoint():
    return f"tcp/127.0.0.1:{_free_port()}"


@pytest.fixture
def service(endpoint):
    svc = VehicleService(listen=endpoint).start()
    yield svc
    svc.stop()


@pytest.fixture
def client(endpoint, service):
    c = Client(endpoint)
    yield c
    c.close()


def test_uplink_from_an_independent_client_gets_checksummed_telemetry(service, client):
    client.wait_until_matched()
    assert client.wait_for(lambda: len(client.truth) > 5)
    packet = encode(6, 1)  # full profile, in two pieces: any chunking is allowed
    client.uplink.put(packet[:1])
    client.uplink.put(packet[1:])
    splitter, parser = LineSplitter(), TelemetryParser()
    full: list[FullTelemetry] = []

    def enough() -> bool:
        full.extend(
            p
            for p in map(parser.parse, splitter.feed(bytes(client.downlink)))
            if isinstance(p, FullTelemetry)
        )
        client.downlink.clear()
        return len(full) >= 20

    assert client.wait_for(enough)
    assert sum(parser.rejected.values()) == 0  # every checksum right
    t_ms = np.array([f.values["t_ms"] for f in full])
    assert (np.diff(t_ms) == 20).all()
    assert service.uplink_bytes == 3


def test_truth_info_and_liveliness(endpoint, service, client):
    assert client.wait_for(lambda: len(client.truth) >= 3)
    assert set(client.truth[-1]) == TRUTH_KEYS
    assert client.truth[-1]["h"] == pytest.approx(0.058, abs=1e-3)
    info = json.loads(next(iter(client.session.get("quad/sim/info"))).ok.payload.to_string())
    assert info["vehicle"] == "sim" and info["firmware"] == "v2"
    assert info["parameters"]["body"]["mass_kg"] == 0.976 and "model" in info
    alive = list(client.session.liveliness().get("quad/sim/alive"))
    assert [str(r.ok.key_expr) for r in alive] == ["quad/sim/alive"]
    service.stop()
    assert client.wait_for(lambda: any("DELETE" in k for k in client.alive_events))


def test_two_vehicles_with_their_own_ids(endpoint):
    with (
        VehicleService("a", listen=endpoint) as a,
        VehicleService("b", listen=f"tcp/127.0.0.1:{_free_port()}", firmware="thesis") as b,
    ):
        ca = Client(endpoint, "a")
        try:
            assert ca.wait_for(lambda: len(ca.truth) > 2)
            info = json.loads(next(iter(ca.session.get("quad/a/info"))).ok.payload.to_string())
            assert info["vehicle"] == "a"
        finally:
            ca.close()
        assert a.ticks > 0 and b.ticks > 0


def test_port_in_use_is_a_one_line_link_error(endpoint, service):
    with pytest.raises(LinkError) as info:
        VehicleService("other", listen=endpoint).start()
    assert "cannot listen on" in str(info.value) and "\n" not in str(info.value)


def test_bad_settings_are_refused():
    for speed in (0, -1, float("nan"), float("inf")):
        with pytest.raises(ServiceError, match="speed must be a positive number"):
            VehicleService(speed=speed)
    with pytest.raises(ServiceError, match="unknown firmware 'v3'"):
        VehicleService(firmware="v3")


def _vehicle_process(port: int) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "quadgs.cli", "vehicle", "--listen", f"tcp/127.0.0.1:{port}"],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stderr=subprocess.PIPE,
        text=True,
    )


def test_quadgs_vehicle_prints_where_it_listens_and_stops_on_ctrl_c():
    port = _free_port()
    proc = _vehicle_process(port)
    try:
        line = proc.stderr.readline()
        assert f"listening on tcp/127.0.0.1:{port}" in line
        second = _vehicle_process(port)
        _, err = second.communicate(timeout=60)
        assert second.returncode == 2
        assert len(err.strip().splitlines()) == 1 and "cannot listen on" in err
        proc.send_signal(signal.SIGINT)
        _, rest = proc.communicate(timeout=20)
        assert proc.returncode == 0
        assert "stopped after" in rest and "Traceback" not in rest
    finally:
        if proc.poll() is None:
            proc.kill()


def test_a_station_cannot_forge_the_truth_another_station_plots(endpoint, service, client):
    assert client.wait_for(lambda: len(client.truth) > 3)
    # Authenticated as a station, and a client (the vehicle routes for clients, not peers).
    forger = zenoh.open(zenoh_config(connect=endpoint, mode="client", role="station"))
    try:
        forged = forger.declare_publisher("quad/sim/truth")
        for _ in range(20):
            forged.put(json.dumps({"h": 42.0}))
        assert client.wait_for(lambda: len(client.truth) > 60)  # a second of real truth
    finally:
        forger.close()
    assert all(record["h"] != 42.0 for record in client.truth)
