"""One controller per vehicle: how fast a take-over is heard, and how fast a dead claim goes.

The layout of docs/fleet.md on loopback: two routers joined over ``tls/``, one simulated
vehicle on one, two stations (:class:`~quadgs.groundstation.station.Station` on a
:class:`~quadgs.protocol.links.ZenohLink` each) on the other. The stations take the vehicle
from each other ``--takes`` times; each time the script measures from the request until the
station that lost it has heard so (its ``in_control()`` is False). Then a station in a child
process claims the vehicle and is killed (SIGKILL) or frozen (SIGSTOP), ``--crashes`` times
each, and the script measures until the vehicle has dropped its claim. Credentials are made
in a temporary XDG_CONFIG_HOME.

Usage: ``.venv/bin/python benchmarks/bench_fleet_control.py [--takes 50] [--crashes 5]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
SUPPORT = str(ROOT / "tests" / "fleet_support.py")
VEHICLE = "v0"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_until(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.0005)
    return True


def summary(name: str, seconds: list[float]) -> str:
    ms = np.array(seconds) * 1e3
    return (
        f"{name}: median {np.median(ms):.1f} ms, p90 {np.percentile(ms, 90):.1f} ms, "
        f"max {ms.max():.1f} ms ({len(ms)} runs)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--takes", type=int, default=50)
    parser.add_argument("--crashes", type=int, default=5)
    args = parser.parse_args()
    os.environ["XDG_CONFIG_HOME"] = tempfile.mkdtemp(prefix="quadgs-bench-")

    import zenoh

    from quadgs.groundstation.station import Station, StationConfig
    from quadgs.protocol.links import LinkState, ZenohLink
    from quadgs.protocol.links.zenoh_keys import zenoh_config
    from quadgs.protocol.links.zenoh_tls import tls_settings
    from quadgs.protocol.links.zenoh_trust import load_trust
    from quadgs.simulator.service import VehicleService

    tls_settings(load_trust().users_file.parent, "router")
    air, ground = (f"tcp/127.0.0.1:{free_port()}" for _ in range(2))
    across = f"tls/127.0.0.1:{free_port()}"
    routers = [
        zenoh.open(zenoh_config(listen=[air, across], mode="router", role="router")),
        zenoh.open(zenoh_config(listen=ground, connect=across, mode="router", role="router")),
    ]
    vehicle = VehicleService(VEHICLE, listen=None, connect=air).start()
    stations = []
    try:
        for name in ("A", "B"):
            link = ZenohLink(ground, VEHICLE, station=name)
            station = Station(link, StationConfig(source="zenoh", vehicle_id=VEHICLE))
            station.start()
            assert link.wait_for_state(LinkState.UP, 10.0), f"station {name} never saw the vehicle"
            stations.append(station)
        first = stations[0]
        first.pilot_present(True)
        assert wait_until(lambda: vehicle.control.holder == "A", 5.0)
        heard = []
        for k in tqdm(range(args.takes), desc="take-overs"):
            taker, loser = stations[(k + 1) % 2], stations[k % 2]
            start = time.monotonic()
            reply = taker.take_control()
            assert reply is not None and reply.granted, reply
            assert wait_until(lambda loser=loser: not loser.in_control(), 5.0)
            heard.append(time.monotonic() - start)
        for station in stations:
            station.pilot_present(False)
        assert wait_until(lambda: vehicle.control.holder is None, 5.0)

        released = {"SIGKILL": [], "SIGSTOP": []}
        for how in tqdm([signal.SIGKILL, signal.SIGSTOP] * args.crashes, desc="crashes"):
            child = subprocess.Popen(
                [sys.executable, SUPPORT, "claim", ground, VEHICLE, "crashing"],
                cwd=ROOT,
                env={**os.environ, "PYTHONPATH": str(ROOT)},
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
            )
            try:
                answer = json.loads(child.stdout.readline())
                assert answer["granted"] is True, answer
                child.send_signal(how)
                start = time.monotonic()
                assert wait_until(lambda: vehicle.control.holder is None, 5.0)
                released[how.name].append(time.monotonic() - start)
            finally:
                child.kill()
                child.wait()
    finally:
        for station in stations:
            station.close()
        vehicle.stop()
        for router in reversed(routers):
            router.close()
    load = os.getloadavg()[0]
    print(f"\n{platform.node()}: {os.cpu_count()} cores, load average {load:.1f}")
    print(summary("take-over heard by the station that lost it", heard))
    for name, seconds in released.items():
        print(summary(f"claim dropped after the holding station's {name}", seconds))


if __name__ == "__main__":
    main()
