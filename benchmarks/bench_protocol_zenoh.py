"""Round trip of a 3-byte uplink packet between two processes on loopback: zenoh against
plain UDP, in the same run.

The echo process is a second Python interpreter (this script with ``--echo``): for zenoh it
subscribes ``quad/bench/uplink`` and puts what it gets on ``quad/bench/downlink``; for UDP
it sends every datagram back. The measuring side sends one packet, waits for it to come
back, and repeats; it reports median and 99th percentile [us]. The station's side of the
zenoh leg is the real :class:`protocol.links.ZenohLink`.

Usage: ``.venv/bin/python benchmarks/bench_protocol_zenoh.py [--samples 2000]``
"""

from __future__ import annotations

import argparse
import os
import platform
import socket
import subprocess
import sys
import threading
import time

import numpy as np
from round_trip_plot import plot_round_trips
from tqdm import tqdm

VEHICLE = "bench"
PACKET = bytes((255, 1, 127))


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def echo_zenoh(endpoint: str) -> None:
    import zenoh

    from quadgs.protocol.links.zenoh_keys import alive_key, downlink_key, uplink_key, zenoh_config

    with zenoh.open(zenoh_config(listen=endpoint)) as session:
        publisher = session.declare_publisher(downlink_key(VEHICLE))
        session.declare_subscriber(
            uplink_key(VEHICLE), lambda sample: publisher.put(sample.payload.to_bytes())
        )
        token = session.liveliness().declare_token(alive_key(VEHICLE))  # dropped = undeclared
        sys.stdin.read()  # until the parent closes our stdin
        token.undeclare()


def echo_udp(port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", port))
        sock.settimeout(0.2)
        stop = threading.Event()
        threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
        while not stop.is_set():
            try:
                data, addr = sock.recvfrom(64)
            except TimeoutError:
                continue
            sock.sendto(data, addr)


def start_echo(kind: str, where: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    return subprocess.Popen(
        [sys.executable, __file__, "--echo", kind, where], stdin=subprocess.PIPE, env=env
    )


def measure_zenoh(samples: int) -> np.ndarray:
    from quadgs.protocol.links import LinkState, ZenohLink

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    echo = start_echo("zenoh", endpoint)
    try:
        link = ZenohLink(endpoint, VEHICLE)
        back = threading.Event()
        link.set_receiver(lambda data: back.set())
        with link:
            if not link.wait_for_state(LinkState.UP, 10.0):
                raise SystemExit("the zenoh echo process never came up")
            return _loop(samples, "zenoh", lambda: link.send(PACKET), back)
    finally:
        echo.stdin.close()
        echo.wait(10)


def measure_udp(samples: int) -> np.ndarray:
    port = free_port()
    echo = start_echo("udp", str(port))
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.settimeout(1.0)
            for _ in range(50):  # until the echo process is listening
                sock.sendto(PACKET, ("127.0.0.1", port))
                try:
                    sock.recvfrom(64)
                    break
                except TimeoutError:
                    continue
            out = np.empty(samples)
            for i in tqdm(range(samples), desc="udp", leave=False):
                t0 = time.perf_counter()
                sock.sendto(PACKET, ("127.0.0.1", port))
                sock.recvfrom(64)
                out[i] = time.perf_counter() - t0
            return out
    finally:
        echo.stdin.close()
        echo.wait(10)


def _loop(samples: int, label: str, send, back: threading.Event) -> np.ndarray:
    for _ in range(50):  # warm-up, and past the first put before matching
        back.clear()
        send()
        back.wait(1.0)
    out = np.empty(samples)
    for i in tqdm(range(samples), desc=label, leave=False):
        back.clear()
        t0 = time.perf_counter()
        send()
        if not back.wait(2.0):
            raise SystemExit(f"{label}: packet {i} never came back")
        out[i] = time.perf_counter() - t0
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--plot", metavar="PNG", help="also draw the round-trip distributions")
    parser.add_argument("--echo", nargs=2, metavar=("KIND", "WHERE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.echo:
        kind, where = args.echo
        echo_zenoh(where) if kind == "zenoh" else echo_udp(int(where))
        return
    udp = measure_udp(args.samples)
    zen = measure_zenoh(args.samples)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}"
    )
    print(f"{'3-byte round trip':24} {'median us':>10} {'p99 us':>10} {'x UDP (median)':>15}")
    for label, t in (("plain UDP echo", udp), ("zenoh (ZenohLink)", zen)):
        med, p99 = np.median(t) * 1e6, np.percentile(t, 99) * 1e6
        print(f"{label:24} {med:10.0f} {p99:10.0f} {med / (np.median(udp) * 1e6):15.1f}")
    if args.plot:
        plot_round_trips(args.plot, (("plain UDP echo", udp), ("zenoh (ZenohLink)", zen)))


if __name__ == "__main__":
    main()
