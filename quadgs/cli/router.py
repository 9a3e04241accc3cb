"""``quadgs router``: a zenoh router for a fleet (a Python session in router mode).

Vehicles and stations connect to the router of their host; routers connect to each other
(``--connect``, ``tls/`` between hosts). The router authenticates everyone like any quadgs
listener and carries only what each role may send (:mod:`quadgs.protocol.links.zenoh_trust`);
routers know each other by their TLS certificate. It runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from quadgs.cli.bridge import open_session
from quadgs.protocol.links.zenoh_keys import DEFAULT_ENDPOINT, zenoh_config

#: A frozen router is declared gone by its neighbours after 1 s instead of zenoh's 10 s.
LEASE_MS = 1000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``quadgs router``."""
    parser.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default {DEFAULT_ENDPOINT}); another "
        "host's must be tls/",
    )
    parser.add_argument(
        "--connect", action="append", metavar="ROUTER", help="another router (repeatable)"
    )


def run(args: argparse.Namespace) -> int:
    """Route until SIGINT or SIGTERM; exit 0 then."""
    listen = args.listen or [DEFAULT_ENDPOINT]
    config = zenoh_config(
        listen=listen, connect=args.connect, mode="router", lease_ms=LEASE_MS, role="router"
    )
    stop = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)
    }
    session = open_session(config, ", ".join(listen))
    try:
        joined = f"; joining {', '.join(args.connect)}" if args.connect else ""
        print(
            f"quadgs router listening on {', '.join(listen)}{joined}", file=sys.stderr, flush=True
        )
        stop.wait()
    finally:
        session.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
