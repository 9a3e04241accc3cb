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
"""

from __future__ import annotations

import json
import logging

import zenoh

from quadgs.protocol.errors import LinkError
from quadgs.protocol.links.base import Link, LinkState
from quadgs.protocol.links.zenoh_keys import (
    DEFAULT_ENDPOINT,
    DEFAULT_VEHICLE,
    alive_key,
    downlink_key,
    info_key,
    uplink_key,
    zenoh_config,
)

log = logging.getLogger(__name__)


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
    """

    def __init__(
        self,
        endpoint: str | None = DEFAULT_ENDPOINT,
        vehicle_id: str = DEFAULT_VEHICLE,
        config_file: str | None = None,
    ) -> None:
        super().__init__(baud=None)
        self.endpoint = endpoint
        self.vehicle_id = vehicle_id
        self._config = zenoh_config(
            connect=endpoint, mode="peer", config_file=config_file, role="station"
        )
        self._uplink_key = uplink_key(vehicle_id)
        self._session: zenoh.Session | None = None
        self._publisher: zenoh.Publisher | None = None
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
        self._publisher = session.declare_publisher(
            self._uplink_key, congestion_control=zenoh.CongestionControl.DROP
        )
        session.declare_subscriber(downlink_key(self.vehicle_id), self._on_downlink)
        session.liveliness().declare_subscriber(
            alive_key(self.vehicle_id), self._on_alive, history=True
        )

    def close(self) -> None:
        """Close the session: its subscribers and their callback threads end with it."""
        self._closed = True
        session, self._session, self._publisher = self._session, None, None
        if session is not None:
            session.close()
            self._set_state(LinkState.DOWN)  # as a closed serial link: nothing is carried

    def _on_downlink(self, sample: zenoh.Sample) -> None:
        if not self._closed:
            self._received(sample.payload.to_bytes())

    def _on_alive(self, sample: zenoh.Sample) -> None:
        if self._closed:
            return
        if sample.kind == zenoh.SampleKind.PUT:
            self._set_state(LinkState.UP)
        else:
            self._set_state(LinkState.DOWN)

    def _write(self, data: bytes) -> bool:
        publisher = self._publisher
        if publisher is None or not publisher.matching_status.matching:
            return False  # nobody subscribes: the bytes would vanish
        publisher.put(data)
        return True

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
