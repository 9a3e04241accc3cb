"""A fleet over two routers in two network namespaces joined by a veth pair (issue 15, item 1).

Host "air" (namespace 1): router A, five simulated vehicles (four in one process, one alone so
it can be killed). Host "ground" (namespace 2): router B, which joins A over ``tls/`` on the
veth pair, and three stations. Everything authenticates as its role. Needs root for
``ip netns``; skipped otherwise.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from quadgs.protocol.links.zenoh_tls import tls_settings
from quadgs.protocol.links.zenoh_trust import load_trust

ROOT = Path(__file__).resolve().parents[1]
SUPPORT = str(ROOT / "tests" / "fleet_support.py")
VEHICLES = ["v0", "v1", "v2", "v3", "v4"]
KILLED = "v4"
LOCAL = "tcp/127.0.0.1:7447"

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("ip") is None, reason="ip netns needs root and iproute2"
)


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True, timeout=10)


@pytest.fixture
def hosts():
    """Two namespaces, ``(air, ground, air_address)``, joined by a veth pair; removed after."""
    tag = f"{os.getpid() % 100000}"
    air, ground = f"qga{tag}", f"qgg{tag}"
    subnet = f"10.{os.getpid() % 200 + 20}.{os.getpid() // 200 % 250}"
    try:
        ip("netns", "add", air)
    except subprocess.CalledProcessError as error:
        pytest.skip(f"ip netns add failed (no network namespaces here): {error.stderr.strip()}")
    try:
        ip("netns", "add", ground)
        ip("link", "add", f"qga{tag}", "type", "veth", "peer", "name", f"qgg{tag}")
        for ns, address in ((air, f"{subnet}.1/30"), (ground, f"{subnet}.2/30")):
            ip("link", "set", ns, "netns", ns)
            ip("-n", ns, "addr", "add", address, "dev", ns)
            ip("-n", ns, "link", "set", ns, "up")
            ip("-n", ns, "link", "set", "lo", "up")
        yield air, ground, f"{subnet}.1"
    finally:
        for ns in (air, ground):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)


class Process:
    """A process in a namespace whose stdout JSON lines are kept (the newest one counts)."""

    def __init__(self, namespace: str, *args: str) -> None:
        self.popen = subprocess.Popen(
            ["ip", "netns", "exec", namespace, sys.executable, *args],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.latest: dict = {}
        self.stderr: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=lambda: self.stderr.extend(self.popen.stderr), daemon=True).start()

    def _read(self) -> None:
        for line in self.popen.stdout:
            if line.startswith("{"):
                self.latest = json.loads(line)

    def send(self, line: str) -> None:
        self.popen.stdin.write(line + "\n")
        self.popen.stdin.flush()

    def stop(self) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)
            with contextlib.suppress(BrokenPipeError):
                self.popen.stdin.close()
            try:
                self.popen.wait(15)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()

    def kill(self) -> None:
        self.popen.kill()
        self.popen.wait()


def quadgs(namespace: str, *args: str) -> Process:
    return Process(namespace, "-m", "quadgs.cli", *args)


def wait_until(predicate, timeout_s: float) -> float | None:
    """Seconds until ``predicate()`` held, or None after ``timeout_s``."""
    start = time.monotonic()
    while not predicate():
        if time.monotonic() - start > timeout_s:
            return None
        time.sleep(0.02)
    return time.monotonic() - start


def every_station_sees(stations: Process, ids, min_rate_hz: float = 0.0) -> bool:
    tables = stations.latest.get("stations", [])
    if len(tables) != 3:
        return False
    for rows in tables:
        by_id = {row["vehicle_id"]: row for row in rows}
        for vid in ids:
            row = by_id.get(vid)
            if row is None or not row["alive"] or row["link_age_s"] > 0.2:
                return False
            if row["rate_hz"] < min_rate_hz:
                return False
    return True


@pytest.mark.timeout(120)
def test_five_vehicles_three_stations_two_routers(hosts):
    air, ground, air_address = hosts
    tls_settings(load_trust().users_file.parent, "router")  # certificates made once, up front
    across = f"tls/{air_address}:7448"
    router_a = quadgs(air, "router", "--listen", LOCAL, "--listen", across)
    router_b = quadgs(ground, "router", "--listen", LOCAL, "--connect", across)
    fleet = Process(air, SUPPORT, "vehicles", LOCAL, *VEHICLES[:-1])
    lone = quadgs(air, "vehicle", "--vehicle", KILLED, "--connect", LOCAL)
    stations = Process(ground, SUPPORT, "stations", LOCAL, "3")
    processes = [stations, lone, fleet, router_b, router_a]
    try:
        seen_s = wait_until(
            lambda: "vehicles" in fleet.latest and every_station_sees(stations, VEHICLES, 45.0),
            60.0,
        )
        assert seen_s is not None, f"not every station saw every vehicle: {stations.latest}"
        firmware = {r["firmware"] for rows in stations.latest["stations"] for r in rows}
        assert firmware == {"v2"}  # each station asked each vehicle's info through 2 routers

        stations.send("fly " + " ".join(VEHICLES[:-1]))
        armed = wait_until(lambda: all(v["armed"] for v in fleet.latest["vehicles"].values()), 5.0)
        assert armed is not None, fleet.latest

        router_a.kill()  # the vehicles' router dies mid-flight
        failsafe_s = wait_until(
            lambda: all(v["failsafe"] for v in fleet.latest["vehicles"].values()), 5.0
        )
        assert failsafe_s is not None, fleet.latest  # 1 s without a packet, then it descends
        assert wait_until(lambda: not every_station_sees(stations, VEHICLES), 3.0) is not None

        router_a = quadgs(air, "router", "--listen", LOCAL, "--listen", across)
        processes[-1] = router_a
        recovered_s = wait_until(lambda: every_station_sees(stations, VEHICLES), 20.0)
        assert recovered_s is not None, stations.latest  # nobody restarted the stations

        lone.kill()
        stale_s = wait_until(
            lambda: all(
                not row["alive"]
                for rows in stations.latest["stations"]
                for row in rows
                if row["vehicle_id"] == KILLED
            ),
            3.0,
        )
        assert stale_s is not None and stale_s < 1.0

        # KILL ALL from a station that never flew them: it releases the latched failsafe ...
        def all_vehicles(key: str, value: bool) -> bool:
            return all(v[key] is value for v in fleet.latest["vehicles"].values())

        stations.send("killall 2")
        assert wait_until(lambda: all_vehicles("failsafe", False), 5.0) is not None
        stations.send("fly " + " ".join(VEHICLES[:-1]))
        assert wait_until(lambda: all_vehicles("armed", True), 5.0) is not None
        stations.send("killall 1")  # ... and stops them in flight, through both routers
        kill_s = wait_until(lambda: all_vehicles("armed", False), 5.0)
        assert kill_s is not None, fleet.latest
        print(
            f"\nfleet: all seen at 45+ Hz after {seen_s:.1f} s; failsafe {failsafe_s:.2f} s "
            f"after the router died; stations recovered {recovered_s:.2f} s after its restart; "
            f"killed vehicle stale in {stale_s:.3f} s; KILL ALL from another station "
            f"disarmed all in {kill_s:.2f} s"
        )
    finally:
        for process in processes:
            process.stop()
