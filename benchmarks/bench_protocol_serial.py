"""Round trip of a 3-byte uplink packet over a pseudo-terminal, against the air time of the
same bytes on the thesis's 9600-baud XBee link.

A second process plays the vehicle on the pty master and writes back every byte it reads.
Measured in the same run:

- ``SerialLink`` (pyserial, its reader thread, the receive callback) on the pty slave;
- baseline: raw ``os.write``/``os.read`` on the slave, no pyserial, no thread.

A pty has no baud rate: the figures are the software's own cost, to set beside the physical
floor: 3 bytes x 10 bits / 9600 baud = 3.1 ms each way, 6.2 ms there and back.

Usage: ``.venv/bin/python benchmarks/bench_protocol_serial.py [--samples 2000]``
"""

from __future__ import annotations

import argparse
import os
import platform
import select
import subprocess
import sys
import threading
import time
import tty

import numpy as np
from round_trip_plot import plot_round_trips
from tqdm import tqdm

PACKET = bytes((255, 3, 127))
AIR_TIME_S = len(PACKET) * 10 / 9600


def echo(fd: int) -> None:
    while True:
        try:
            data = os.read(fd, 64)
        except OSError:
            return  # the slave side closed: the benchmark is over
        if not data:
            return
        os.write(fd, data)


def round_trip_raw(slave: int) -> float:
    t0 = time.perf_counter()
    os.write(slave, PACKET)
    got = b""
    while len(got) < len(PACKET):
        if not select.select([slave], [], [], 5.0)[0]:
            raise SystemExit("the echo process does not answer")
        got += os.read(slave, 64)
    return time.perf_counter() - t0


def measure_raw(slave: int, samples: int) -> np.ndarray:
    for _ in range(20):  # the first ones wait for the echo process to start
        round_trip_raw(slave)
    return np.array([round_trip_raw(slave) for _ in tqdm(range(samples), desc="raw", leave=False)])


def measure_link(path: str, samples: int) -> np.ndarray:
    from quadgs.protocol.links import LinkState, SerialLink

    link = SerialLink(path, baud=9600)
    got = bytearray()
    back = threading.Event()

    def on_bytes(data: bytes) -> None:
        got.extend(data)
        if len(got) >= len(PACKET):
            back.set()

    link.set_receiver(on_bytes)
    out = np.empty(samples)
    with link:
        if not link.wait_for_state(LinkState.UP, 5.0):
            raise SystemExit(f"cannot open {path}")
        for i in tqdm(range(samples), desc="SerialLink", leave=False):
            got.clear()
            back.clear()
            t0 = time.perf_counter()
            link.send(PACKET)
            if not back.wait(2.0):
                raise SystemExit(f"packet {i} never came back")
            out[i] = time.perf_counter() - t0
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--plot", metavar="PNG", help="also draw the round-trip distributions")
    parser.add_argument("--echo-fd", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.echo_fd is not None:
        echo(args.echo_fd)
        return
    master, slave = os.openpty()
    tty.setraw(slave)
    tty.setraw(master)
    vehicle = subprocess.Popen(
        [sys.executable, __file__, "--echo-fd", str(master)], pass_fds=(master,)
    )
    os.close(master)
    try:
        raw = measure_raw(slave, args.samples)
        link = measure_link(os.ttyname(slave), args.samples)
    finally:
        os.close(slave)
        vehicle.wait(10)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    )
    print(f"{'3-byte round trip':28} {'median us':>10} {'p99 us':>10} {'/ air time 9600':>16}")
    rows = [("raw pty read/write", raw), ("SerialLink (pyserial)", link)]
    for label, t in rows:
        med, p99 = np.median(t), np.percentile(t, 99)
        print(f"{label:28} {med * 1e6:10.0f} {p99 * 1e6:10.0f} {med / AIR_TIME_S:16.3f}")
    print(f"{'air time one way, 9600 baud':28} {AIR_TIME_S * 1e6:10.0f}")
    if args.plot:
        plot_round_trips(args.plot, rows, AIR_TIME_S, "air time one way, 9600 baud")


if __name__ == "__main__":
    main()
