"""``quadgs zenoh-config``: a zenoh client configuration for tools of one's own.

It prints a JSON5 configuration that any zenoh client opens as it is (``zenoh.Config.from_file``
in Python, ``-c FILE`` elsewhere): client mode, the endpoints to connect to, scouting off, and
the user and password of the role asked for, made on first use like every quadgs session's
(:mod:`quadgs.protocol.links.zenoh_trust`). Write it where only you can read it::

    (umask 077; quadgs zenoh-config --role station > station.json5)
"""

from __future__ import annotations

import argparse

from quadgs.protocol.links.zenoh_keys import DEFAULT_ENDPOINT, client_config_text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``quadgs zenoh-config``."""
    parser.add_argument(
        "--role",
        choices=("station", "vehicle"),
        required=True,
        help="station: may publish uplinks and read telemetry; vehicle: may publish a "
        "downlink, its liveliness and answer info (on a router)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to connect to (repeatable; default {DEFAULT_ENDPOINT}); another "
        "host's must be tls/",
    )


def run(args: argparse.Namespace) -> int:
    """Print the configuration on stdout."""
    print(client_config_text(args.role, args.connect or DEFAULT_ENDPOINT), end="")
    return 0
