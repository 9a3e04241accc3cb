"""``quadgs vehicle``: the simulated vehicle alone, as a zenoh service (CLI.md, PROTOCOL.md)."""

from __future__ import annotations

import argparse
import gc
import signal
import sys
import threading

from quadgs.protocol.firmwares import VEHICLE_FIRMWARES
from quadgs.protocol.links.zenoh_keys import DEFAULT_ENDPOINT, DEFAULT_VEHICLE
from quadgs.simulator.calibration import add_calibration_argument, twin_effects
from quadgs.simulator.effects import add_effect_arguments
from quadgs.simulator.service import VehicleService

#: The process's GIL switch interval [s] (Python's default is 5 ms): a tick whose thread
#: wakes while a zenoh callback holds the GIL waits at most this long for it.
VEHICLE_SWITCH_INTERVAL_S = 0.0005


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``quadgs vehicle``."""
    parser.add_argument("--vehicle", default=DEFAULT_VEHICLE, metavar="ID", help="vehicle id")
    parser.add_argument(
        "--listen",
        metavar="ENDPOINT",
        help=f"zenoh endpoint to listen on (default {DEFAULT_ENDPOINT}, none with --connect)",
    )
    parser.add_argument(
        "--connect", action="append", metavar="ROUTER", help="a fleet's router (repeatable)"
    )
    parser.add_argument("--firmware", choices=VEHICLE_FIRMWARES, default="v2")
    add_effect_arguments(parser)
    add_calibration_argument(parser)
    parser.add_argument(
        "--speed", type=float, default=1.0, help="simulated seconds per second (default 1)"
    )
    parser.add_argument("--zenoh-config", default=None, metavar="FILE", help="zenoh JSON5 file")


def run(args: argparse.Namespace) -> int:
    """Serve until Ctrl-C (or SIGTERM); returns the exit code."""
    listen = args.listen if args.listen or args.connect else DEFAULT_ENDPOINT
    service = VehicleService(
        vehicle_id=args.vehicle,
        listen=listen,
        connect=args.connect,
        firmware=args.firmware,
        effects=twin_effects(args, args.firmware),
        seed=args.seed,
        speed=args.speed,
        config_file=args.zenoh_config,
    )
    sys.setswitchinterval(VEHICLE_SWITCH_INTERVAL_S)
    done = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: done.set())
    service.start()
    # Everything loaded so far (numba's compiled kernels, zenoh) stays: keep it out of the
    # collector's way so that a full collection does not stall a tick.
    gc.freeze()
    try:
        where = f"listening on {listen}" if listen else f"connecting to {', '.join(args.connect)}"
        print(
            f"vehicle {args.vehicle!r} ({args.firmware}) {where}; "
            f"keys quad/{args.vehicle}/*; Ctrl-C to stop",
            file=sys.stderr,
            flush=True,
        )
        while not done.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        service.stop()
        signal.signal(signal.SIGTERM, previous)
    print(f"vehicle {args.vehicle!r} stopped after {service.ticks} ticks", file=sys.stderr)
    return 0
