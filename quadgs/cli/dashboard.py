"""``quadgs`` with no command: the dashboard (``docs/cli.md``).

With neither ``--serial`` nor ``--zenoh`` it starts the built-in simulated vehicle on zenoh
(loopback) and connects to it the way it would to any vehicle published on zenoh.
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import logging
import signal
import sys
import threading
import warnings
from pathlib import Path

from quadgs.cli.mavlink import add_mavlink_key_argument
from quadgs.errors import QuadgsError
from quadgs.protocol.firmwares import WIRE_FIRMWARES
from quadgs.simulator.calibration import add_calibration_argument
from quadgs.simulator.effects import add_effect_arguments

DEFAULT_PORT = 8080
DEFAULT_HOST = "127.0.0.1"
DEFAULT_BAUD = 115200
DEFAULT_SIM_LISTEN = "tcp/127.0.0.1:7447"
FOXGLOVE_PORT = 8765  # Foxglove's usual WebSocket port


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
        choices=WIRE_FIRMWARES,
        help="the vehicle's firmware (default v2; on zenoh the vehicle's info says)",
    )
    parser.add_argument("--vehicle", default="sim", metavar="ID", help="vehicle id (default sim)")
    parser.add_argument(
        "--station",
        metavar="NAME",
        help="this station's name in a fleet, as other stations see it (default HOST-PID)",
    )
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="web port (default 8080)")
    parser.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help="address to serve the page on (default 127.0.0.1; anything else is reachable "
        "from other machines, and the page then needs the token of the URL printed)",
    )
    parser.add_argument("--record", metavar="DIR", help="record every flight into DIR")
    parser.add_argument(
        "--record-gzip",
        action="store_true",
        help="write recordings gzip-compressed (.csv.gz; quadgs analyze reads them as they are)",
    )
    parser.add_argument(
        "--format",
        choices=("csv", "mcap"),
        default="csv",
        help="recording format (default csv, which the page replays and analyzes; mcap "
        "opens in Foxglove and PlotJuggler)",
    )
    parser.add_argument(
        "--sim-listen",
        default=DEFAULT_SIM_LISTEN,
        metavar="ENDPOINT",
        help="where the built-in simulated vehicle listens (default tcp/127.0.0.1:7447)",
    )
    parser.add_argument(
        "--mavlink",
        metavar="ENDPOINT",
        help="also show the vehicle to MAVLink ground stations on ENDPOINT "
        "(e.g. udpout:127.0.0.1:14550, where QGroundControl listens)",
    )
    add_mavlink_key_argument(parser)
    parser.add_argument(
        "--foxglove",
        nargs="?",
        type=int,
        const=FOXGLOVE_PORT,
        metavar="PORT",
        help=f"also serve a live view for Foxglove on ws://127.0.0.1:PORT "
        f"(default {FOXGLOVE_PORT}; off without the flag)",
    )
    add_effect_arguments(parser)
    add_calibration_argument(parser)


def _terminal_log() -> None:
    """The station's own events (link up and down, refused pages) as one line each."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("quadgs: %(message)s"))
    logger = logging.getLogger("quadgs")
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False


def _quiet_viser() -> None:
    """No warning for an update to a tab that just closed.

    A tab can close while the pusher draws it or while its controls are still being built;
    viser then warns that the message "will never be delivered", which is the point.
    """
    warnings.filterwarnings(
        "ignore", message=r"Queued a \w+ on a closed connection", category=UserWarning
    )


def run(args: argparse.Namespace) -> int:
    """Start the dashboard and serve until interrupted."""
    from quadgs.groundstation.session import open_session

    if args.host != DEFAULT_HOST:
        print(
            f"quadgs: warning: serving on {args.host}, not 127.0.0.1: anyone who can reach "
            "this address and has the URL printed below (its token) can fly the vehicle; "
            "the page is plain HTTP, so the token is readable on the network",
            file=sys.stderr,
        )
    if not 0 < args.port < 65536:
        raise DashboardArgumentError(f"--port {args.port} is not a TCP port (1..65535)")
    if args.foxglove is not None and not 0 < args.foxglove < 65536:
        raise DashboardArgumentError(f"--foxglove {args.foxglove} is not a TCP port (1..65535)")
    if args.foxglove is not None and importlib.util.find_spec("foxglove") is None:
        raise DashboardArgumentError(
            "--foxglove needs foxglove-sdk: pip install 'quadgs[foxglove]'"
        )
    if args.serial is not None and not Path(args.serial).exists():
        raise DashboardArgumentError(f"--serial {args.serial}: no such device")
    if args.calibration is not None and (args.serial is not None or args.zenoh is not None):
        raise DashboardArgumentError(
            "--calibration calibrates the built-in simulated vehicle; it does not go with "
            "--serial or --zenoh"
        )
    if args.record is not None and Path(args.record).is_file():
        raise DashboardArgumentError(f"--record {args.record} is a file, not a directory")

    if args.mavlink is not None:
        from quadgs.mavlink.endpoint import read_key
        from quadgs.mavlink.signing import check_endpoint

        args.mavlink_key = read_key(args.mavlink_key_file)
        check_endpoint(args.mavlink, args.mavlink_key)
    _terminal_log()
    _quiet_viser()

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with open_session(args) as session:
        # One write per line: print() writes the text and its newline apart (unbuffered
        # output), and the station's thread logging "link up" to stderr can come between.
        sys.stdout.write(f"quadgs: dashboard on {session.dashboard.url}\n")
        sys.stdout.write(f"quadgs: {session.description}\n")
        sys.stdout.flush()
        # What start-up made (numba, zenoh, viser, the twin) lives as long as the process: out
        # of the cyclic collector's reach, a full collection no longer holds the GIL for about
        # 100 ms of CPU, stalling KILL and the built-in vehicle's tick with it
        # (benchmarks/bench_gs_kill_path.py --gc-freeze).
        gc.freeze()
        try:
            while not stop.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass
    return 0
