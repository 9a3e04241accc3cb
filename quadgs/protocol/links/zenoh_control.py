"""Who controls a vehicle, over zenoh: the vehicle's authority and a station's claim.

The vehicle side is the authority, because stations can crash (docs/fleet.md, "One
controller per vehicle"). Its keys, beside PROTOCOL.md's:

- ``quad/<id>/control``: the vehicle's queryable. A query's payload is JSON
  ``{"op": "claim" | "take" | "release" | "state", "station": NAME}``; the reply is JSON
  ``{"granted": bool, "holder": NAME or null, "reason": str}``.
- ``quad/<id>/controller``: the vehicle puts ``{"holder": NAME or null}`` whenever the holder
  changes, so the station that lost control learns it at once.
- ``quad/<id>/controller/<station>``: a liveliness token the claiming station holds. Its going
  (a crash: milliseconds; a frozen station: its 1 s lease) releases the claim.
- Every uplink sample carries its station's name as the zenoh attachment; the vehicle passes
  the holder's bytes and only the KILL packets of anyone else
  (:class:`~quadgs.protocol.control_gate.ControlGate`).

:class:`ControlAuthority` is the vehicle's half (the simulated vehicle and the serial bridge
use it); :class:`ControlClaim` is a station's (:class:`~quadgs.protocol.links.ZenohLink`).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable

import zenoh

from quadgs.protocol.control_gate import ClaimReply, ControlGate
from quadgs.protocol.links.zenoh_keys import (
    check_station,
    control_key,
    controller_key,
    controller_token_key,
)

log = logging.getLogger(__name__)

#: What a station may ask of ``quad/<id>/control``.
OPS = ("claim", "take", "release", "state")
#: How long a station waits for the vehicle's answer to a claim [s].
CLAIM_TIMEOUT_S = 1.0


def station_of(sample: zenoh.Sample) -> str | None:
    """The sending station's name from an uplink sample's attachment (None: unnamed)."""
    attachment = sample.attachment
    if attachment is None:
        return None
    try:
        return attachment.to_bytes().decode("ascii")
    except UnicodeDecodeError:
        return None


def _reply_json(reply: ClaimReply) -> str:
    return json.dumps({"granted": reply.granted, "holder": reply.holder, "reason": reply.reason})


class ControlAuthority:
    """The vehicle's side: the gate, its queryable, its state key and the claim tokens.

    Parameters
    ----------
    session : zenoh.Session
        The vehicle's open session.
    vehicle_id : str
        The ``<id>`` of the keys.
    has_kill : bool or None
        Whether the firmware has a motors command (None: not known); see ControlGate.
    clock : callable
        Monotonic seconds.
    """

    def __init__(
        self,
        session: zenoh.Session,
        vehicle_id: str,
        has_kill: bool | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.vehicle_id = vehicle_id
        self._clock = clock
        self._lock = threading.Lock()
        self._gate = ControlGate(has_kill)
        self._announced: str | None = None
        self._prefix = f"{controller_key(vehicle_id)}/"
        self._state = session.declare_publisher(controller_key(vehicle_id))
        self._entities = [
            self._state,
            session.declare_queryable(control_key(vehicle_id), self._on_query),
            session.liveliness().declare_subscriber(
                controller_token_key(vehicle_id), self._on_token, history=True
            ),
        ]

    @property
    def holder(self) -> str | None:
        """The station that holds the vehicle now, or None."""
        with self._lock:
            return self._gate.state(self._clock())

    @property
    def dropped_packets(self) -> int:
        """Uplink packets refused because their station did not hold the vehicle."""
        with self._lock:
            return self._gate.dropped_packets

    def close(self) -> None:
        """Undeclare the queryable, the state publisher and the token subscriber."""
        for entity in reversed(self._entities):
            entity.undeclare()
        self._entities = []

    def filter(self, sample: zenoh.Sample) -> bytes:
        """The bytes of an uplink sample that may reach the vehicle (see ControlGate.filter)."""
        data = sample.payload.to_bytes()
        with self._lock:
            passed = self._gate.filter(station_of(sample), data, self._clock())
        self._announce()
        return passed

    def _announce(self) -> None:
        """Put the holder on ``quad/<id>/controller`` if it changed since last said."""
        with self._lock:
            holder = self._gate.state(self._clock())
            if holder == self._announced:
                return
            self._announced = holder
            # Put under the lock: two changes in quick succession go out in their order.
            self._state.put(json.dumps({"holder": holder}))

    def _on_token(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if not key.startswith(self._prefix):
            return
        station = key[len(self._prefix) :]
        with self._lock:
            self._gate.token(station, sample.kind == zenoh.SampleKind.PUT)
        self._announce()

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            request = json.loads(query.payload.to_bytes()) if query.payload is not None else {}
            op, station = request.get("op"), check_station(request.get("station"))
        except (ValueError, AttributeError) as error:
            query.reply_err(json.dumps({"error": f"bad control request: {error}"}))
            return
        if op not in OPS:
            query.reply_err(json.dumps({"error": f"op {op!r} is not one of {', '.join(OPS)}"}))
            return
        now = self._clock()
        with self._lock:
            if op == "release":
                reply = self._gate.release(station)
            elif op == "state":
                holder = self._gate.state(now)
                reply = ClaimReply(holder == station, holder, "state")
            else:
                reply = self._gate.claim(station, take=op == "take", now_s=now)
        if reply.granted and op != "state":
            log.info("vehicle %s: %s (%s)", self.vehicle_id, reply.reason, station)
        self._announce()
        query.reply(control_key(self.vehicle_id), _reply_json(reply))


class ControlClaim:
    """A station's side: its token, its requests and the vehicle's holder as last heard.

    ``on_holder(holder)`` is called on zenoh's thread whenever the vehicle announces a holder.
    :meth:`claim`, :meth:`release` and :meth:`ask` wait for the vehicle's reply: never call
    them from a zenoh callback.

    Parameters
    ----------
    session : zenoh.Session
        The station's open session.
    vehicle_id : str
        The vehicle claimed.
    station : str
        This station's name (letters, digits, ``_ . -``), unique across the fleet.
    on_holder : callable, optional
        Called with the new holder (a name or None).
    """

    def __init__(
        self,
        session: zenoh.Session,
        vehicle_id: str,
        station: str,
        on_holder: Callable[[str | None], None] | None = None,
    ) -> None:
        self.vehicle_id = vehicle_id
        self.station = check_station(station)
        self._session = session
        self._on_holder = on_holder
        self._lock = threading.Lock()
        self._token: zenoh.LivelinessToken | None = None
        #: Whether the vehicle has answered or announced (False: it does not arbitrate yet).
        self.arbitrated = False
        self._holder: str | None = None
        self._subscriber = session.declare_subscriber(controller_key(vehicle_id), self._on_state)

    @property
    def holder(self) -> str | None:
        """The holder as the vehicle last said (None: nobody, or not heard yet)."""
        return self._holder

    @property
    def holding(self) -> bool:
        """Whether the vehicle last said this station holds it."""
        return self._holder == self.station

    def _set_holder(self, holder: str | None) -> None:
        with self._lock:
            self.arbitrated = True
            changed = holder != self._holder
            self._holder = holder
        if changed and self._on_holder is not None:
            self._on_holder(holder)

    def forget(self) -> None:
        """The vehicle went out of reach: its last word on who holds it no longer stands.

        Cut off, the vehicle drops a holder whose token it stops seeing, and says so on a
        path that is down: kept, that word would have this station think it still holds the
        vehicle when the link comes back, and never claim it again.
        """
        with self._lock:
            changed = self._holder is not None
            self._holder = None
        if changed and self._on_holder is not None:
            self._on_holder(None)

    def _on_state(self, sample: zenoh.Sample) -> None:
        try:
            holder = json.loads(sample.payload.to_bytes()).get("holder")
        except (ValueError, AttributeError):
            return
        self._set_holder(holder if isinstance(holder, str) else None)

    def _request(self, op: str, timeout_s: float) -> ClaimReply | None:
        payload = json.dumps({"op": op, "station": self.station})
        try:
            replies = self._session.get(
                control_key(self.vehicle_id), payload=payload, timeout=timeout_s
            )
            for reply in replies:
                if reply.ok is None:
                    continue
                answer = json.loads(reply.ok.payload.to_bytes())
                holder = answer.get("holder")
                result = ClaimReply(
                    bool(answer.get("granted")),
                    holder if isinstance(holder, str) else None,
                    str(answer.get("reason", "")),
                )
                self._set_holder(result.holder)
                return result
        except (zenoh.ZError, ValueError, AttributeError) as error:
            log.warning("control of %s: %s", self.vehicle_id, error)
        return None

    def claim(self, take: bool = False, timeout_s: float = CLAIM_TIMEOUT_S) -> ClaimReply | None:
        """Ask to hold the vehicle (``take``: even from another station).

        Returns
        -------
        ClaimReply or None
            The vehicle's answer; None if it did not answer in ``timeout_s`` [s] (a vehicle
            that does not arbitrate, or one not reachable yet).
        """
        with self._lock:
            if self._token is None:
                # Before the request, so that the vehicle sees the token no later than it
                # grants; it drops a holder whose token it never sees.
                key = controller_token_key(self.vehicle_id, self.station)
                self._token = self._session.liveliness().declare_token(key)
        reply = self._request("take" if take else "claim", timeout_s)
        if reply is not None and not reply.granted:
            self._drop_token()
        return reply

    def ask(self, timeout_s: float = CLAIM_TIMEOUT_S) -> ClaimReply | None:
        """Who holds the vehicle now (None: no answer in ``timeout_s`` [s])."""
        return self._request("state", timeout_s)

    def _drop_token(self) -> None:
        with self._lock:
            token, self._token = self._token, None
        if token is not None:
            token.undeclare()

    def release(self, timeout_s: float = CLAIM_TIMEOUT_S) -> None:
        """Let go: tell the vehicle (if it answers) and drop the token (which is enough)."""
        if self._token is not None and self.arbitrated:
            self._request("release", timeout_s)
        self._drop_token()

    def close(self, timeout_s: float = CLAIM_TIMEOUT_S) -> None:
        """Release and stop listening (the session stays open)."""
        self.release(timeout_s)
        self._subscriber.undeclare()
