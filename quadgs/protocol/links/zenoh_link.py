"""The station's end of a zenoh link to a simulated or bridged vehicle (PROTOCOL.md keys).

Uplink bytes are published on ``quad/<id>/uplink``, downlink bytes arrive on
``quad/<id>/downlink``, and the vehicle's liveliness token ``quad/<id>/alive`` is the
link's state: CONNECTING until the token is first seen, UP while it exists, DOWN once it
is gone (a killed vehicle: milliseconds; a frozen one: its lease, 1 s to 10 s).

The session authenticates as a ``station`` (:mod:`~quadgs.protocol.links.zenoh_trust`): the
vehicle or router it connects to lets it publish uplinks and read telemetry, and lets nobody
else publish on the downlink key, so what arrives there is the vehicle's. The session is a
peer that connects to the vehicle's endpoint and retries in the background, so ``open()``
returns at once even if the vehicle is not running yet (a zenoh client would block in
``open()`` until it answers).

Every uplink sample carries the station's name as its attachment, and :meth:`ZenohLink.claim`
asks the vehicle for control (:mod:`~quadgs.protocol.links.zenoh_control`): one station flies a
vehicle, anyone's KILL goes through. :meth:`ZenohLink.retarget` moves the link to another
vehicle on the same session (the dashboard's vehicle switch), releasing the previous one.
"""

from __future__ import annotations

import json
import logging
import os
import re
import socket
from collections.abc import Callable

import zenoh

from quadgs.protocol.control_gate import ClaimReply
from quadgs.protocol.errors import LinkError
from quadgs.protocol.links.base import Link, LinkState
from quadgs.protocol.links.zenoh_control import CLAIM_TIMEOUT_S, ControlClaim
from quadgs.protocol.links.zenoh_keys import (
    DEFAULT_ENDPOINT,
    DEFAULT_VEHICLE,
    alive_key,
    check_station,
    downlink_key,
    info_key,
    uplink_key,
    zenoh_config,
)

log = logging.getLogger(__name__)

#: A station's session is declared gone this soon after it freezes [ms]: its claim goes with it.
LEASE_MS = 1000


def default_station_name() -> str:
    """``<host>-<pid>``: unique per station process, in a key's characters."""
    host = re.sub(r"[^A-Za-z0-9_.-]", "-", socket.gethostname()) or "station"
    return f"{host}-{os.getpid()}"


class ZenohLink(Link):
    """A link to vehicle ``vehicle_id`` over zenoh.

    Parameters
    ----------
    endpoint : str or None
        Where the vehicle (or a router) listens, e.g. ``tcp/127.0.0.1:7447``; None to rely
        on ``config_file`` alone.
    vehicle_id : str
        The ``<vehicle>`` of the keys.
    config_file : str, optional
        A zenoh JSON5 configuration (routers, other hosts).
    station : str, optional
        This station's name in the fleet (default :func:`default_station_name`).
    """

    def __init__(
        self,
        endpoint: str | None = DEFAULT_ENDPOINT,
        vehicle_id: str = DEFAULT_VEHICLE,
        config_file: str | None = None,
        station: str | None = None,
    ) -> None:
        super().__init__(baud=None)
        self.endpoint = endpoint
        alive_key(vehicle_id)  # a bad vehicle id is refused before anything opens
        self.vehicle_id = vehicle_id
        self.station = check_station(default_station_name() if station is None else station)
        self._attachment = self.station.encode("ascii")
        self._config = zenoh_config(
            connect=endpoint,
            mode="peer",
            config_file=config_file,
            role="station",
            lease_ms=LEASE_MS,
        )
        self._session: zenoh.Session | None = None
        self._publisher: zenoh.Publisher | None = None
        self._declared: list = []
        self._claim: ControlClaim | None = None
        self._control_listener: Callable[[str | None], None] | None = None
        self._closed = False

    def __repr__(self) -> str:
        return f"ZenohLink({self.endpoint!r}, {self.vehicle_id!r})"

    @property
    def session(self) -> zenoh.Session:
        """The open zenoh session, for other keys of the vehicle (``truth``)."""
        if self._session is None:
            raise LinkError(f"{self!r} is not open")
        return self._session

    def open(self) -> None:
        """Open the session and declare the publisher and the subscribers."""
        if self._session is not None:
            return
        try:
            session = zenoh.open(self._config)
        except zenoh.ZError as error:
            raise LinkError(f"zenoh: cannot open a session to {self.endpoint}: {error}") from None
        self._session = session
        self._closed = False
        self._declare(self.vehicle_id)

    def _declare(self, vehicle_id: str) -> None:
        session = self.session
        # Samples of the previous vehicle still in zenoh's queues are told apart by this id.
        self._publisher = session.declare_publisher(
            uplink_key(vehicle_id), congestion_control=zenoh.CongestionControl.DROP
        )
        self._claim = ControlClaim(session, vehicle_id, self.station, self._on_holder)
        self._declared = [
            self._publisher,
            session.declare_subscriber(
                downlink_key(vehicle_id), lambda s, v=vehicle_id: self._on_downlink(s, v)
            ),
            session.liveliness().declare_subscriber(
                alive_key(vehicle_id), lambda s, v=vehicle_id: self._on_alive(s, v), history=True
            ),
        ]

    def _undeclare(self) -> None:
        claim, self._claim = self._claim, None
        if claim is not None:
            claim.close()
        declared, self._declared, self._publisher = self._declared, [], None
        for entity in declared:
            entity.undeclare()

    def retarget(self, vehicle_id: str) -> None:
        """Carry vehicle ``vehicle_id`` from now on: release and forget the previous one.

        The state is CONNECTING until the new vehicle's token is seen (at once if it is up).
        """
        alive_key(vehicle_id)  # a bad id is refused before anything changes
        self._undeclare()
        self.vehicle_id = vehicle_id
        self._set_state(LinkState.CONNECTING)
        if self._session is not None:
            self._declare(vehicle_id)

    def close(self) -> None:
        """Release the vehicle and close the session (its callback threads end with it)."""
        self._closed = True
        if self._session is not None:
            self._undeclare()
        session, self._session = self._session, None
        if session is not None:
            session.close()
            self._set_state(LinkState.DOWN)  # as a closed serial link: nothing is carried

    def _on_downlink(self, sample: zenoh.Sample, vehicle_id: str) -> None:
        if not self._closed and vehicle_id == self.vehicle_id:
            self._received(sample.payload.to_bytes())

    def _on_alive(self, sample: zenoh.Sample, vehicle_id: str) -> None:
        if self._closed or vehicle_id != self.vehicle_id:
            return
        if sample.kind == zenoh.SampleKind.PUT:
            self._set_state(LinkState.UP)
            return
        self._set_state(LinkState.DOWN)
        claim = self._claim
        if claim is not None:
            # After DOWN, so that a station does not claim a vehicle it just lost, and
            # before UP: a pilot waiting for the vehicle claims it at UP.
            claim.forget()

    def _write(self, data: bytes) -> bool:
        publisher = self._publisher
        if publisher is None or not publisher.matching_status.matching:
            return False  # nobody subscribes: the bytes would vanish
        publisher.put(data, attachment=self._attachment)
        return True

    # -- one controller per vehicle ---------------------------------------------------------

    def set_control_listener(self, callback: Callable[[str | None], None] | None) -> None:
        """Call ``callback(holder)`` (zenoh's thread) whenever the vehicle names its holder."""
        self._control_listener = callback

    def _on_holder(self, holder: str | None) -> None:
        listener = self._control_listener
        if listener is not None and not self._closed:
            listener(holder)

    def claim(self, take: bool = False, timeout_s: float = CLAIM_TIMEOUT_S) -> ClaimReply | None:
        """Ask the vehicle for control (``take``: from another station too; explicit).

        Returns None when the vehicle did not answer in ``timeout_s`` [s]: it does not
        arbitrate (an older vehicle) or is not reachable yet. Not from a zenoh callback.
        """
        claim = self._claim
        return None if claim is None else claim.claim(take, timeout_s)

    def release_claim(self) -> None:
        """Let go of the vehicle (its failsafe, or another station, takes over)."""
        claim = self._claim
        if claim is not None:
            claim.release()

    @property
    def control_holder(self) -> str | None:
        """The station the vehicle last named as its holder (None: nobody, or not heard)."""
        claim = self._claim
        return None if claim is None else claim.holder

    @property
    def arbitrated(self) -> bool:
        """Whether the vehicle has said who holds it (it runs the one-controller rule)."""
        claim = self._claim
        return claim is not None and claim.arbitrated

    def info(self, timeout_s: float = 1.0) -> dict | None:
        """The vehicle's ``info`` queryable answer (JSON), or None if none came in time."""
        replies = self.session.get(info_key(self.vehicle_id), timeout=timeout_s)
        for reply in replies:
            if reply.ok is not None:
                try:
                    return json.loads(reply.ok.payload.to_bytes())
                except ValueError:
                    log.warning("%s: info reply is not JSON", self)
        return None
