"""Live vehicle timing: tick lateness of ``VehicleService`` and its CPU cost.

Serves the v2 vehicle on a loopback zenoh endpoint for ``--seconds``, as ``quadgs vehicle``
runs it (same GIL switch interval), with a station in another process (subscribed to the
downlink and truth, sending the station's 20 Hz uplink), then reports how late each 50 Hz
tick started after its monotonic deadline (p50, p99, max) and the vehicle process's CPU
use. The target of issue 3: p99 < 5 ms.
Also the real-time factor the vehicle could reach: one ``SimulatedVehicle.step`` from
Python, timed alone, and whether the tick count follows the wall clock (``ticks`` against
``seconds x 50 x speed``: no drift beyond a stall; ``--speed 4`` checks the faster clock).

Run: ``.venv/bin/python benchmarks/bench_sim_realtime.py [--seconds 20] [--speed 1] [--plot DIR]``.
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from quadgs.cli.vehicle import VEHICLE_SWITCH_INTERVAL_S
from quadgs.protocol.uplink import encode
from quadgs.simulator.service import VehicleService
from quadgs.simulator.vehicle import SimulatedVehicle


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# The station: another process, as in real use, counting downlink samples.
_STATION = """
import sys, time, zenoh
from quadgs.protocol.links.zenoh_keys import zenoh_config
from quadgs.protocol.uplink import encode
count = [0]
with zenoh.open(zenoh_config(connect=sys.argv[1], role="station")) as s:
    d = s.declare_subscriber("quad/sim/downlink", lambda x: count.__setitem__(0, count[0] + 1))
    t = s.declare_subscriber("quad/sim/truth", lambda x: None)
    up = s.declare_publisher("quad/sim/uplink")
    end = time.monotonic() + float(sys.argv[2])
    k = 0
    while time.monotonic() < end:
        up.put(encode(5, k % 255))
        k += 1
        time.sleep(0.05)
    d.undeclare()
    t.undeclare()
    up.undeclare()
print(count[0])
"""


def _step_cost(steps: int = 3000) -> float:
    vehicle = SimulatedVehicle("v2")
    for _ in range(40):
        vehicle.step()
    t0 = time.perf_counter()
    for k in range(steps):
        vehicle.receive(encode(5, k % 255))
        vehicle.step()
    return (time.perf_counter() - t0) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--speed", type=float, default=1.0, help="the service's time factor")
    parser.add_argument("--plot", default=None, metavar="DIR", help="write a histogram PNG")
    args = parser.parse_args()

    endpoint = f"tcp/127.0.0.1:{_port()}"
    sys.setswitchinterval(VEHICLE_SWITCH_INTERVAL_S)
    with VehicleService(listen=endpoint, speed=args.speed) as service:
        station = subprocess.Popen(
            [sys.executable, "-c", _STATION, endpoint, str(args.seconds + 1.0)],
            stdout=subprocess.PIPE,
            text=True,
        )
        c0, w0 = time.process_time(), time.monotonic()
        time.sleep(args.seconds)
        cpu, wall = time.process_time() - c0, time.monotonic() - w0
        lateness = service.lateness_s()
        ticks = service.ticks
        received = [int(station.communicate(timeout=30)[0].strip() or 0)]
    ms = lateness * 1e3
    p50, p99 = np.percentile(ms, [50, 99])
    step_s = _step_cost()
    print(
        f"{ticks} ticks in {wall:.1f} s ({ticks / wall:.2f} Hz); lateness p50 {p50:.3f} ms, "
        f"p99 {p99:.3f} ms, max {ms.max():.3f} ms (target p99 < 5 ms: "
        f"{'met' if p99 < 5 else 'MISSED'}); downlink samples at the client {received[0]}"
    )
    due = wall * args.speed / service.params.firmware.period_s
    print(
        f"ticks against the wall clock at speed {args.speed:g}: {ticks} of {due:.0f} due "
        f"({ticks - due:+.0f}, {service.rebases} re-based after a stall)"
    )
    print(
        f"CPU of the vehicle process: {100 * cpu / wall:.1f} % of a core; "
        f"one step from Python {step_s * 1e6:.0f} us: real-time factor up to "
        f"{0.02 / step_s:.0f}x"
    )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        out = Path(args.plot)
        out.mkdir(parents=True, exist_ok=True)
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.hist(ms, bins=60, log=True)
        ax.axvline(5.0, color="r", linestyle="--", label="5 ms target (p99)")
        ax.set_xlabel("tick lateness [ms]")
        ax.set_ylabel("ticks")
        ax.set_title(f"VehicleService, {ticks} ticks: p99 {p99:.2f} ms")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "sim_tick_lateness.png", dpi=120)
        print(f"wrote {out / 'sim_tick_lateness.png'}")


if __name__ == "__main__":
    main()
