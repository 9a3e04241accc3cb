"""One dashboard session: the vehicle (built-in or remote), its link, the station, the page.

:func:`open_session` is what ``quadgs`` runs; tests and benchmarks use it too, so they drive
the same assembly a user gets.
"""

from __future__ import annotations

import argparse
import json
import socket
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

from quadgs.groundstation.app import Dashboard
from quadgs.groundstation.control import ControlArbiter
from quadgs.groundstation.fleet import Fleet
from quadgs.groundstation.recorder import FlightRecorder
from quadgs.groundstation.station import Station, StationConfig
from quadgs.protocol.errors import LinkError
from quadgs.protocol.firmwares import WIRE_FIRMWARES, WireFirmware
from quadgs.protocol.links import Link, LinkState, ZenohLink, open_link
from quadgs.protocol.links.zenoh_keys import check_station, truth_key

if TYPE_CHECKING:  # imported where it is made: a station without the simulator starts faster
    from quadgs.simulator.service import VehicleService

#: Where the page's Record button writes when ``--record`` was not given.
DEFAULT_RECORD_DIR = "recordings"
#: How long to wait for a remote vehicle's info reply [s].
INFO_TIMEOUT_S = 2.0


@dataclass
class Session:
    """What :func:`open_session` started."""

    dashboard: Dashboard
    station: Station
    description: str
    endpoint: str | None = None


class TruthFeed:
    """The flown vehicle's ground truth into the station, on the link's session.

    :meth:`follow` moves it to another vehicle (the dashboard switched); a vehicle that
    publishes no truth (a bridged one) just sends nothing.
    """

    def __init__(self, link: ZenohLink, station: Station) -> None:
        self._link = link
        self._station = station
        self._subscriber = None
        self.follow(link.vehicle_id)

    def _on_sample(self, sample, vehicle_id: str) -> None:
        if vehicle_id != self._station.config.vehicle_id:
            return  # still queued from the vehicle flown before
        try:
            truth = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if isinstance(truth, dict):
            self._station.feed_truth(truth)

    def follow(self, vehicle_id: str) -> None:
        """Feed ``vehicle_id``'s truth from now on."""
        if self._subscriber is not None:
            self._subscriber.undeclare()
        # Lives as long as the link's session: closing the link ends it.
        self._subscriber = self._link.session.declare_subscriber(
            truth_key(vehicle_id), lambda sample: self._on_sample(sample, vehicle_id)
        )


def _sim_listen_hint(error: LinkError, endpoint: str) -> str:
    """``error`` of the built-in vehicle's listen on ``endpoint``, with the flag that helps.

    The usual cause is a second ``quadgs`` while the first one's vehicle holds the endpoint.
    """
    text = str(error)
    if "in use" not in text:
        return f"{text} (--sim-listen ENDPOINT chooses where the built-in vehicle listens)"
    with socket.socket() as probe:  # a port free now, as an example the user can paste
        probe.bind(("127.0.0.1", 0))
        free = probe.getsockname()[1]
    return (
        f"{text} (another quadgs's vehicle?): start this one's built-in vehicle on another "
        f"endpoint with --sim-listen tcp/127.0.0.1:{free}, or fly that vehicle with "
        f"--zenoh {endpoint}"
    )


def _recorder(args: argparse.Namespace, source: str, firmware: WireFirmware) -> FlightRecorder:
    """``--record DIR`` records every flight; without it the page's button records into
    :data:`DEFAULT_RECORD_DIR` (created only when asked)."""
    meta: dict[str, object] = {"source": source, "vehicle": args.vehicle, "firmware": firmware}
    if source == "serial":
        meta["baud"] = args.baud
    compress = args.record_gzip
    file_format = getattr(args, "format", "csv")
    if args.record is None:
        return FlightRecorder(
            DEFAULT_RECORD_DIR, meta, auto=False, compress=compress, file_format=file_format
        )
    return FlightRecorder(args.record, meta, auto=True, compress=compress, file_format=file_format)


@dataclass
class _VehicleLink:
    """The link to the vehicle a session flies, and what is known of it so far."""

    link: Link
    source: str  # "serial", "zenoh" or "sim"
    description: str
    firmware: WireFirmware
    endpoint: str | None = None
    baud: int | None = None
    service: VehicleService | None = None  # the built-in vehicle, started after the page


def _vehicle_link(args: argparse.Namespace) -> _VehicleLink:
    """The link the flags choose (``--serial``, ``--zenoh`` or the built-in vehicle); the
    built-in vehicle's service is made but not started."""
    firmware = args.firmware or "v2"
    if args.serial is not None:
        return _VehicleLink(
            open_link(f"serial://{args.serial}?baud={args.baud}"),
            "serial",
            f"flying the vehicle on {args.serial} at {args.baud} baud ({firmware})",
            firmware,
            baud=args.baud,
        )
    service = None
    if args.zenoh is not None:
        source, endpoint = "zenoh", args.zenoh
        description = f"flying vehicle {args.vehicle!r} on zenoh at {endpoint}"
    else:
        from quadgs.simulator.calibration import twin_effects
        from quadgs.simulator.service import VehicleService

        source, endpoint = "sim", args.sim_listen
        service = VehicleService(
            vehicle_id=args.vehicle,
            listen=endpoint,
            firmware=firmware,
            effects=twin_effects(args, firmware),
            seed=args.seed,
            speed=1.0,
        )
        description = (
            f"flying the built-in simulated vehicle {args.vehicle!r} ({firmware}), "
            f"on zenoh at {endpoint}"
        )
        if getattr(args, "calibration", None):
            description += f", calibrated by {args.calibration}"
    station_name = getattr(args, "station", None)
    # Checked before it goes into the URL, where a '&' would start another option.
    named = f"&station={check_station(station_name)}" if station_name else ""
    link = open_link(f"zenoh://{endpoint}?vehicle={args.vehicle}{named}")
    return _VehicleLink(link, source, description, firmware, endpoint, service=service)


def _ask_remote(v: _VehicleLink, args: argparse.Namespace, stack: ExitStack) -> bool:
    """Ask a remote vehicle what it is before flying it: its firmware (unless ``--firmware``
    says) goes into ``v``; True if it publishes its ground truth (a simulated vehicle)."""
    v.link.open()  # idempotent: the station's start() opens it again
    stack.callback(v.link.close)
    # The session connects in the background: ask once the vehicle's token is seen.
    up = v.link.wait_for_state(LinkState.UP, INFO_TIMEOUT_S)
    info = v.link.info(timeout_s=INFO_TIMEOUT_S) if up else None
    truth = False
    if info is not None:
        if args.firmware is None and info.get("firmware") in WIRE_FIRMWARES:
            v.firmware = str(info["firmware"])
        truth = "model" in info
    if info is None and args.firmware is None:
        v.description += " (it did not answer yet: firmware v2 assumed, --firmware sets it)"
    else:
        v.description += f", firmware {v.firmware}"
    return truth


def _start_extras(
    args: argparse.Namespace, station: Station, arbiter: ControlArbiter, stack: ExitStack
) -> str:
    """The MAVLink endpoint and the Foxglove live view the flags ask for; what they add to
    the session's description."""
    added = ""
    if getattr(args, "mavlink", None) is not None:
        from quadgs.mavlink.endpoint import MavlinkEndpoint

        mavlink = MavlinkEndpoint(
            station, arbiter, args.mavlink, getattr(args, "mavlink_key", None)
        )
        mavlink.start()
        stack.callback(mavlink.close)
        added += f"; MAVLink system 1 on {args.mavlink}"
    if getattr(args, "foxglove", None) is not None:
        from quadgs.groundstation.foxglove_live import FoxgloveLive

        live = FoxgloveLive(station, args.foxglove)
        live.start()
        stack.callback(live.close)
        added += f"; Foxglove live view on {live.url}"
    return added


@contextmanager
def open_session(args: argparse.Namespace) -> Iterator[Session]:
    """Start the vehicle (if built in), the link, the station and the page; close all after.

    ``args`` carries the dashboard flags of :mod:`quadgs.cli.dashboard`.
    """
    with ExitStack() as stack:
        v = _vehicle_link(args)
        truth = _ask_remote(v, args, stack) if args.zenoh is not None else v.source == "sim"
        config = StationConfig(
            firmware=v.firmware, source=v.source, vehicle_id=args.vehicle, baud=v.baud
        )
        recorder = _recorder(args, v.source, v.firmware)
        station = Station(v.link, config, recorder=recorder)
        arbiter = ControlArbiter()
        dashboard = Dashboard(
            station,
            host=args.host,
            port=args.port,
            recorder=recorder,
            truth=truth,
            vehicle_label=f"{args.vehicle} · {v.firmware}",
            arbiter=arbiter,
        )
        stack.callback(dashboard.close)
        if v.service is not None:
            # After the page: a busy web port is reported before the vehicle is started.
            try:
                v.service.start()
            except LinkError as error:
                raise LinkError(_sim_listen_hint(error, v.endpoint)) from None
            stack.callback(v.service.stop)
        station.start()
        stack.callback(station.close)
        if isinstance(v.link, ZenohLink):
            # Every vehicle this session reaches (through routers: a fleet), beside the one
            # flown; closed before the link (the stack unwinds last in, first out).
            fleet = Fleet(v.link.session)
            stack.callback(fleet.close)
            dashboard.attach_fleet(fleet)
            # A bridged vehicle publishes no truth; one switched to later may.
            dashboard.on_switch = TruthFeed(v.link, station).follow
        v.description += _start_extras(args, station, arbiter, stack)
        yield Session(dashboard, station, v.description, v.endpoint)
