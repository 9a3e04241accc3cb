"""Forced disarm from a MAVLink ground station to motors off, median and worst.

Run from the repository root::

    .venv/bin/python benchmarks/bench_mavlink_kill.py --trials 20

It starts the real ``quadgs --mavlink udpout:127.0.0.1:P`` (built-in simulated vehicle), a
pymavlink ground station listening on P, and an independent zenoh observer of the vehicle's
downlink. Each trial arms, climbs for a moment (motors spinning), then sends
``COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM`` with param2 21196; the latency is from just
before the send to the first downlink line, as the observer receives it, with ``armed = 0``
and all four PWM at 0 (the same machine's wall clock).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.gs_support import VehicleObserver, motors_stopped, start_dashboard
from tests.mavlink_support import Gcs, free_udp_port, wait_for


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--out", type=Path, help="write the figures as JSON here")
    args = parser.parse_args()
    port = free_udp_port()
    gcs = Gcs(f"udpin:127.0.0.1:{port}")
    dash = start_dashboard(["--mavlink", f"udpout:127.0.0.1:{port}"])
    observer = VehicleObserver(dash.endpoint)
    latencies_ms: list[float] = []
    try:
        if observer.wait_line(lambda v: True, 60.0) is None:
            raise SystemExit("no telemetry from the vehicle")
        for _ in tqdm(range(args.trials), desc="forced disarm", unit="trial"):
            gcs.arm()
            if observer.wait_line(lambda v: v["armed"] == 1, 5.0, after_s=time.time()) is None:
                raise SystemExit("the vehicle did not arm")
            end = time.monotonic() + 0.6
            while time.monotonic() < end:  # climb: the motors spin
                gcs.manual(z=1000)
                time.sleep(0.05)
            if not wait_for(lambda: any(observer.latest()[f"pwm{i}"] > 0 for i in (1, 2)), 3):
                raise SystemExit("the motors did not spin")
            sent_s = time.time()
            gcs.arm(arm=False, force=True)
            line = observer.wait_line(motors_stopped, 5.0, after_s=sent_s)
            if line is None:
                raise SystemExit("the motors did not stop")
            latencies_ms.append((line.wall_s - sent_s) * 1e3)
            gcs.manual(z=0)
            time.sleep(1.0)  # let it settle on the floor before the next trial
    finally:
        observer.close()
        dash.stop()
        gcs.close()
    lat = np.array(latencies_ms)
    result = {
        "trials": len(lat),
        "median_ms": float(np.median(lat)),
        "p95_ms": float(np.percentile(lat, 95)),
        "worst_ms": float(lat.max()),
    }
    print(json.dumps(result, indent=2))
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
