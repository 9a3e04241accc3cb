"""``quadgs bridge``: publish a real vehicle's serial link on zenoh, byte for byte.

Downlink bytes read from the serial device go out on ``quad/<id>/downlink`` as they come;
bytes put on ``quad/<id>/uplink`` are written to the device unchanged. While the device is
open the bridge holds the liveliness token ``quad/<id>/alive``, so a station sees the
vehicle come and go with the cable; ``quad/<id>/info`` answers with what the bridge knows
(the firmware is not known to it). The bridge is the vehicle's side of the one-controller rule
(docs/fleet.md): only the controlling station's uplink reaches the device, and anyone's KILL.
The bridge runs until SIGINT or SIGTERM. It is a ``vehicle`` role session: only authenticated
stations reach the device (:mod:`quadgs.protocol.links.zenoh_trust`).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

import zenoh

from quadgs.protocol.errors import LinkError
from quadgs.protocol.links.base import LinkState
from quadgs.protocol.links.serial_link import DEFAULT_BAUD, SerialLink
from quadgs.protocol.links.zenoh_control import ControlAuthority
from quadgs.protocol.links.zenoh_keys import (
    DEFAULT_ENDPOINT,
    DEFAULT_VEHICLE,
    alive_key,
    downlink_key,
    info_key,
    uplink_key,
    zenoh_config,
)

LEASE_MS = 1000
"""A frozen bridge is declared gone after 1 s instead of zenoh's 10 s."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``quadgs bridge`` (CLI.md)."""
    parser.add_argument("--serial", required=True, metavar="DEV", help="serial device or URL")
    parser.add_argument("--baud", type=int, default=DEFAULT_BAUD, help="bit/s (default 115200)")
    parser.add_argument(
        "--vehicle", default=DEFAULT_VEHICLE, metavar="ID", help="vehicle id (default sim)"
    )
    parser.add_argument(
        "--listen",
        default=DEFAULT_ENDPOINT,
        metavar="ENDPOINT",
        help=f"zenoh endpoint to listen on (default {DEFAULT_ENDPOINT})",
    )
    parser.add_argument(
        "--connect", metavar="ENDPOINT", help="also connect to this zenoh endpoint (a router)"
    )
    parser.add_argument("--zenoh-config", metavar="FILE", help="a zenoh JSON5 configuration")


def open_session(config: zenoh.Config, listen: str) -> zenoh.Session:
    """Open a zenoh session; a port in use or a bad endpoint becomes a one-line LinkError."""
    try:
        return zenoh.open(config)
    except zenoh.ZError as error:
        text = str(error)
        if "Address already in use" in text:
            raise LinkError(f"cannot listen on {listen}: address already in use") from None
        raise LinkError(f"cannot open zenoh on {listen}: {text.splitlines()[0]}") from None


def say(line: str) -> None:
    """One whole line to stderr in one write, so lines from two threads never interleave."""
    sys.stderr.write(line + "\n")
    sys.stderr.flush()


class Bridge:
    """The serial link and the zenoh session wired together (``close()`` undoes it all)."""

    def __init__(self, session: zenoh.Session, link: SerialLink, vehicle_id: str) -> None:
        self.session = session
        self.link = link
        self.vehicle_id = vehicle_id
        self._token: zenoh.LivelinessToken | None = None
        self._token_lock = threading.Lock()
        self._publisher = session.declare_publisher(
            downlink_key(vehicle_id), congestion_control=zenoh.CongestionControl.BLOCK
        )
        self.control = ControlAuthority(session, vehicle_id)
        # the uplink subscriber exists before the token, so a station that waits for the
        # token never puts into the void
        session.declare_subscriber(uplink_key(vehicle_id), self._on_uplink)
        session.declare_queryable(info_key(vehicle_id), self._on_info)
        link.set_receiver(self._publisher.put)
        link.set_state_listener(self._on_state)

    def _on_uplink(self, sample: zenoh.Sample) -> None:
        data = self.control.filter(sample)
        if data:
            self.link.send(data)

    def _on_info(self, query: zenoh.Query) -> None:
        info = {
            "vehicle": self.vehicle_id,
            "firmware": "unknown",
            "source": "serial",
            "device": self.link.port,
            "baud": self.link.baud,
            "state": self.link.state.value,
        }
        query.reply(info_key(self.vehicle_id), json.dumps(info))

    def _on_state(self, state: LinkState) -> None:
        with self._token_lock:
            if state is LinkState.UP and self._token is None:
                self._token = self.session.liveliness().declare_token(alive_key(self.vehicle_id))
            elif state is not LinkState.UP and self._token is not None:
                self._token.undeclare()
                self._token = None
        say(f"quadgs bridge: {self.link.port} {state.value}")

    def close(self) -> None:
        self.control.close()
        self.link.close()
        self.session.close()


def run(args: argparse.Namespace) -> int:
    """Bridge until SIGINT or SIGTERM; exit 0 then."""
    link = SerialLink(args.serial, args.baud)
    alive_key(args.vehicle)  # a bad vehicle id is refused before anything opens
    config = zenoh_config(
        listen=args.listen,
        connect=args.connect,
        config_file=args.zenoh_config,
        lease_ms=LEASE_MS,
        role="vehicle",
    )
    session = open_session(config, args.listen)
    stop = threading.Event()
    previous = {
        sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        bridge = Bridge(session, link, args.vehicle)
    except BaseException:
        session.close()
        raise
    try:
        # said before the link opens: its reader thread reports "up" on a line of its own
        say(
            f"quadgs bridge: {args.serial} at {args.baud} baud is vehicle {args.vehicle!r} "
            f"on {args.listen}"
        )
        link.open()
        stop.wait()
    finally:
        bridge.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0
