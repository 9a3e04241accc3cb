"""``quadgs mavlink``: a vehicle on zenoh shown as a MAVLink 2 system, without the dashboard.

The vehicle's own ground station for standard tools (QGroundControl, Mission Planner,
MAVProxy): its telemetry goes out on ``--out`` and their commands come back the same way
(docs/mavlink.md). The single-controller rule holds among the ground stations of this one
process; do not fly the same vehicle from a dashboard at the same time.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from quadgs.mavlink.signing import DEFAULT_ENDPOINT
from quadgs.protocol.links.zenoh_keys import DEFAULT_VEHICLE

#: How long to wait for the vehicle's info reply [s].
INFO_TIMEOUT_S = 2.0


def add_mavlink_key_argument(parser: argparse.ArgumentParser) -> None:
    """``--mavlink-key-file``, shared with the dashboard."""
    parser.add_argument(
        "--mavlink-key-file",
        metavar="FILE",
        help="MAVLink 2 signing key: a file holding a passphrase or 64 hex digits (else "
        "QUADGS_MAVLINK_KEY); required for an endpoint beyond 127.0.0.1",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``quadgs mavlink``."""
    parser.add_argument(
        "--zenoh", required=True, metavar="ENDPOINT", help="the zenoh endpoint of the vehicle"
    )
    parser.add_argument("--vehicle", default=DEFAULT_VEHICLE, metavar="ID", help="vehicle id")
    parser.add_argument(
        "--out",
        default=DEFAULT_ENDPOINT,
        metavar="ENDPOINT",
        help=f"MAVLink endpoint as pymavlink names it (default {DEFAULT_ENDPOINT})",
    )
    parser.add_argument(
        "--firmware", choices=("v2", "thesis"), help="the vehicle's firmware (default: its info)"
    )
    add_mavlink_key_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT or SIGTERM."""
    from quadgs.groundstation.control import ControlArbiter
    from quadgs.groundstation.station import Station, StationConfig
    from quadgs.mavlink.endpoint import MavlinkEndpoint, read_key
    from quadgs.mavlink.signing import check_endpoint
    from quadgs.protocol.links import LinkState, open_link

    key = read_key(args.mavlink_key_file)
    check_endpoint(args.out, key)  # refused before anything opens
    link = open_link(f"zenoh://{args.zenoh}?vehicle={args.vehicle}")
    firmware = args.firmware
    link.open()
    try:
        if firmware is None:
            info = (
                link.info(timeout_s=INFO_TIMEOUT_S)
                if link.wait_for_state(LinkState.UP, INFO_TIMEOUT_S)
                else None
            )
            found = None if info is None else info.get("firmware")
            firmware = found if found in ("v2", "thesis") else "v2"
        config = StationConfig(firmware=firmware, source="zenoh", vehicle_id=args.vehicle)
        station = Station(link, config)
        endpoint = MavlinkEndpoint(station, ControlArbiter(), args.out, key)
        stop = threading.Event()
        previous = {
            sig: signal.signal(sig, lambda *_: stop.set())
            for sig in (signal.SIGINT, signal.SIGTERM)
        }
        station.start()
        try:
            endpoint.start()
            print(
                f"quadgs mavlink: vehicle {args.vehicle!r} ({firmware}) on zenoh at {args.zenoh} "
                f"is MAVLink system 1 on {args.out}" + (" (signed)" if key is not None else ""),
                file=sys.stderr,
                flush=True,
            )
            stop.wait()
        finally:
            endpoint.close()
            station.close()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
    finally:
        link.close()
    return 0
