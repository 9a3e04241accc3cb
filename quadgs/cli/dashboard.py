"""``quadgs`` with no command: the dashboard (``shared/spec/CLI.md``).

With neither ``--serial`` nor ``--zenoh`` it starts the built-in simulated vehicle on zenoh
(loopback) and connects to it the way it would to any vehicle published on zenoh.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from quadgs.errors import QuadgsError
from quadgs.simulator.calibration import add_calibration_argument
from quadgs.simulator.effects import add_effect_arguments

DEFAULT_PORT = 8080
DEFAULT_HOST = "127.0.0.1"
DEFAULT_BAUD = 115200
DEFAULT_SIM_LISTEN = "tcp/127.0.0.1:7447"


class DashboardArgumentError(QuadgsError, ValueError):
    """Flags that do not go together."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The dashboard's flags."""
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--serial", metavar="DEV", help="fly a real vehicle on this serial port")
    source.add_argument(
        "--zenoh", metavar="ENDPOINT", help="fly a vehicle published on zenoh at ENDPOINT"
    )
    parser.add_argument(
        "--baud", type=int, default=DEFAULT_BAUD, help="serial baud rate (default 115200)"
    )
    parser.add_argument(
        "--firmware",
        choices=("v2", "thesis"),
        help="the vehicle's firmware (default v2; on zenoh the vehicle's info says)",
    )
    parser.add_argument("--vehicle", default="sim", metavar="ID", help="vehicle id (default sim)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="web port (default 8080)")
    parser.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help="address to serve the page on (default 127.0.0.1; anything else is reachable "
        "from other machines, without authentication)",
    )
    parser.add_argument("--record", metavar="DIR", help="record every flight into DIR")
    parser.add_argument(
        "--sim-listen",
        default=DEFAULT_SIM_LISTEN,
        metavar="ENDPOINT",
        help="where the built-in simulated vehicle listens (default tcp/127.0.0.1:7447)",
    )
    add_effect_arguments(parser)
    add_calibration_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Start the dashboard and serve until interrupted."""
    from quadgs.groundstation.session import open_session

    if args.host != DEFAULT_HOST:
        print(
            f"quadgs: warning: serving on {args.host}, not 127.0.0.1: anyone who can reach "
            "this address can fly the vehicle (the page has no login)",
            file=sys.stderr,
        )
    if not 0 < args.port < 65536:
        raise DashboardArgumentError(f"--port {args.port} is not a TCP port (1..65535)")
    if args.serial is not None and not Path(args.serial).exists():
        raise DashboardArgumentError(f"--serial {args.serial}: no such device")
    if args.calibration is not None and (args.serial is not None or args.zenoh is not None):
        raise DashboardArgumentError(
            "--calibration calibrates the built-in simulated vehicle; it does not go with "
            "--serial or --zenoh"
        )
    if args.record is not None and Path(args.record).is_file():
        raise DashboardArgumentError(f"--record {args.record} is a file, not a directory")

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with open_session(args) as session:
        print(f"quadgs: dashboard on {session.dashboard.url}", flush=True)
        print(f"quadgs: {session.description}", flush=True)
        try:
            while not stop.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass
    return 0
