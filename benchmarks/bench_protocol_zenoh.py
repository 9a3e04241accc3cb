"""Round trip of a 3-byte uplink packet between two processes on loopback: zenoh against
plain UDP, in the same run; zenoh bare, authenticated (usrpwd and access control, what every
quadgs session does) and authenticated over TLS; and the cost of opening an authenticated
session.

The echo process is a second Python interpreter (this script with ``--echo``): for zenoh it
subscribes ``quad/bench/uplink`` and puts what it gets on ``quad/bench/downlink``; for UDP
it sends every datagram back. The measuring side sends one packet, waits for it to come
back, and repeats; it reports median and 99th percentile [us]. The station's side of the
zenoh legs are sessions made by ``zenoh_config`` with and without a role, and the real
:class:`protocol.links.ZenohLink` (what a station adds: statistics, parsing). Credentials
are made in a temporary XDG_CONFIG_HOME.

Usage: ``.venv/bin/python benchmarks/bench_protocol_zenoh.py [--samples 2000] [--opens 30]``
"""

from __future__ import annotations

import argparse
import os
import platform
import socket
import subprocess
import sys
import tempfile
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


def echo_zenoh(endpoint: str, role: str | None) -> None:
    import zenoh

    from quadgs.protocol.links.zenoh_keys import alive_key, downlink_key, uplink_key, zenoh_config

    with zenoh.open(zenoh_config(listen=endpoint, role=role)) as session:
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


def measure_zenoh(
    samples: int, authenticated: bool, protocol: str = "tcp", link: bool = False
) -> np.ndarray:
    endpoint = f"{protocol}/127.0.0.1:{free_port()}"
    echo = start_echo("zenoh-auth" if authenticated else "zenoh", endpoint)
    label = f"zenoh {protocol} {'auth' if authenticated else 'bare'}"
    try:
        if link:
            return _through_link(samples, endpoint, label + " link")
        return _through_session(samples, endpoint, label, "station" if authenticated else None)
    finally:
        echo.stdin.close()
        echo.wait(10)


def _through_link(samples: int, endpoint: str, label: str) -> np.ndarray:
    from quadgs.protocol.links import LinkState, ZenohLink

    link = ZenohLink(endpoint, VEHICLE)
    back = threading.Event()
    link.set_receiver(lambda data: back.set())
    with link:
        if not link.wait_for_state(LinkState.UP, 10.0):
            raise SystemExit("the zenoh echo process never came up")
        return _loop(samples, label, lambda: link.send(PACKET), back)


def _through_session(samples: int, endpoint: str, label: str, role: str | None) -> np.ndarray:
    import zenoh

    from quadgs.protocol.links.zenoh_keys import downlink_key, uplink_key, zenoh_config

    back = threading.Event()
    with zenoh.open(zenoh_config(connect=endpoint, role=role)) as session:
        session.declare_subscriber(downlink_key(VEHICLE), lambda sample: back.set())
        publisher = session.declare_publisher(
            uplink_key(VEHICLE), congestion_control=zenoh.CongestionControl.DROP
        )
        deadline = time.monotonic() + 10
        while not publisher.matching_status.matching:
            if time.monotonic() > deadline:
                raise SystemExit("the zenoh echo process never came up")
            time.sleep(0.01)
        return _loop(samples, label, lambda: publisher.put(PACKET), back)


def measure_opens(opens: int, authenticated: bool) -> np.ndarray:
    """Time [s] from ``zenoh.open`` to the echo's subscriber matched, per session."""
    import zenoh

    from quadgs.protocol.links.zenoh_keys import uplink_key, zenoh_config

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    echo = start_echo("zenoh-auth" if authenticated else "zenoh", endpoint)
    role = "station" if authenticated else None
    out = np.empty(opens)
    try:
        for i in tqdm(range(-3, opens), desc=f"open {'auth' if authenticated else 'bare'}"):
            t0 = time.perf_counter()
            with zenoh.open(zenoh_config(connect=endpoint, role=role)) as session:
                publisher = session.declare_publisher(uplink_key(VEHICLE))
                deadline = time.monotonic() + 10
                while not publisher.matching_status.matching:
                    if time.monotonic() > deadline:
                        raise SystemExit("the zenoh echo process never came up")
                    time.sleep(0.0005)
                if i >= 0:  # the first few wait for the echo process to start
                    out[i] = time.perf_counter() - t0
    finally:
        echo.stdin.close()
        echo.wait(10)
    return out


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
    parser.add_argument("--opens", type=int, default=30, help="sessions opened per kind")
    parser.add_argument("--plot", metavar="PNG", help="also draw the round-trip distributions")
    parser.add_argument("--echo", nargs=2, metavar=("KIND", "WHERE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.echo:
        kind, where = args.echo
        if kind == "udp":
            echo_udp(int(where))
        else:
            echo_zenoh(where, "vehicle" if kind == "zenoh-auth" else None)
        return
    with tempfile.TemporaryDirectory() as home:
        os.environ["XDG_CONFIG_HOME"] = home  # never the user's own credentials
        legs = [
            ("plain UDP echo", measure_udp(args.samples)),
            ("zenoh tcp, bare", measure_zenoh(args.samples, authenticated=False)),
            ("zenoh tcp, auth+ACL", measure_zenoh(args.samples, authenticated=True)),
            ("zenoh tls, auth+ACL", measure_zenoh(args.samples, True, protocol="tls")),
            ("ZenohLink tcp, auth+ACL", measure_zenoh(args.samples, True, link=True)),
        ]
        opens = [
            ("open, bare", measure_opens(args.opens, authenticated=False)),
            ("open, auth+ACL", measure_opens(args.opens, authenticated=True)),
        ]
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}"
    )
    udp = legs[0][1]
    print(f"{'3-byte round trip':24} {'median us':>10} {'p99 us':>10} {'x UDP (median)':>15}")
    for label, t in legs:
        med, p99 = np.median(t) * 1e6, np.percentile(t, 99) * 1e6
        print(f"{label:24} {med:10.0f} {p99:10.0f} {med / (np.median(udp) * 1e6):15.1f}")
    print(f"{'session open to matched':24} {'median ms':>10} {'p90 ms':>10}")
    for label, t in opens:
        print(f"{label:24} {np.median(t) * 1e3:10.2f} {np.percentile(t, 90) * 1e3:10.2f}")
    if args.plot:
        plot_round_trips(args.plot, legs)


if __name__ == "__main__":
    main()
