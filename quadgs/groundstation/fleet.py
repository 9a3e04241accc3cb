"""The vehicles a station can see through its routers, found by their liveliness tokens.

:class:`Fleet` watches ``quad/*/alive`` (with history: vehicles already up are listed at once)
and ``quad/*/downlink`` on a zenoh session, asks each new vehicle's ``info`` once for its
firmware and its holder, and reads the ``armed`` field of full-profile lines and the holders
the vehicles announce (``quad/*/controller``, docs/fleet.md). :meth:`Fleet.rows` is a table
for the page: id, firmware, armed, whether the token is held, link age (time since the last
downlink bytes), the downlink rate over the last second and the station that flies it. A
vehicle whose token went away stays listed, marked gone, so a station sees what it lost.
:meth:`Fleet.kill_all` sends KILL to every vehicle listed, whoever holds its control (KILL from
any station always works).
"""

from __future__ import annotations

import collections
import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from quadgs.protocol.downlink import FullTelemetry, TelemetryDecoder
from quadgs.protocol.firmwares import TABLE, ReportedFirmware, capabilities
from quadgs.protocol.links.zenoh_keys import KEY_PREFIX, control_key, info_key, uplink_key
from quadgs.protocol.uplink import Var, encode

#: Downlink sample times kept per vehicle for the rate [s of history].
RATE_WINDOW_S = 1.0
#: How long to wait for a vehicle's info reply [s].
INFO_TIMEOUT_S = 2.0
#: The name the list asks a vehicle's holder under (asking grants nothing).
FLEET_WATCHER = "fleet-list"


@dataclass(frozen=True)
class FleetRow:
    """One vehicle as the station sees it now."""

    vehicle_id: str
    firmware: ReportedFirmware
    armed: bool | None
    alive: bool
    link_age_s: float
    rate_hz: float
    #: The vehicle publishes its ground truth (its info names a model).
    simulated: bool = False
    #: The station that holds the vehicle (None: nobody, or a vehicle that does not say).
    holder: str | None = None


@dataclass
class _Seen:
    decoder: TelemetryDecoder = field(default_factory=TelemetryDecoder)
    firmware: ReportedFirmware = "?"
    simulated: bool = False
    holder: str | None = None
    armed: bool | None = None
    alive: bool = False
    last_rx_s: float = float("-inf")
    rx_times_s: collections.deque[float] = field(default_factory=collections.deque)


def _vehicle_of(key_expr: object) -> str:
    parts = str(key_expr).split("/")
    return parts[1] if len(parts) == 3 and parts[0] == KEY_PREFIX else ""


class Fleet:
    """What ``session`` sees of every vehicle (thread-safe; callbacks on zenoh's threads).

    Parameters
    ----------
    session : zenoh.Session
        An open, authenticated station session (connected to a router).
    clock : callable
        Monotonic seconds; ``time.monotonic`` by default.
    """

    def __init__(self, session: zenoh.Session, clock: Callable[[], float] = time.monotonic) -> None:
        self._session = session
        self._clock = clock
        self._lock = threading.Lock()
        self._seen: dict[str, _Seen] = {}
        self._entities = [
            session.declare_subscriber(f"{KEY_PREFIX}/*/downlink", self._on_downlink),
            session.declare_subscriber(f"{KEY_PREFIX}/*/controller", self._on_holder),
            session.liveliness().declare_subscriber(
                f"{KEY_PREFIX}/*/alive", self._on_alive, history=True
            ),
        ]

    def close(self) -> None:
        """Undeclare the subscribers (the session stays open)."""
        for entity in self._entities:
            entity.undeclare()
        self._entities = []

    def _entry(self, vehicle_id: str) -> _Seen:
        seen = self._seen.get(vehicle_id)
        if seen is None:
            seen = self._seen[vehicle_id] = _Seen()
        return seen

    def _on_alive(self, sample: zenoh.Sample) -> None:
        vehicle_id = _vehicle_of(sample.key_expr)
        if not vehicle_id:
            return
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            seen = self._entry(vehicle_id)
            ask = alive and seen.firmware == "?"
            seen.alive = alive
        if ask:
            # Not from zenoh's callback thread: a get waits for replies that thread delivers.
            threading.Thread(target=self._ask_info, args=(vehicle_id,), daemon=True).start()

    def _set_holder(self, vehicle_id: str, payload: bytes) -> None:
        holder = json.loads(payload).get("holder")
        with self._lock:
            self._entry(vehicle_id).holder = holder if isinstance(holder, str) else None

    def _on_holder(self, sample: zenoh.Sample) -> None:
        vehicle_id = _vehicle_of(sample.key_expr)
        if vehicle_id:
            try:
                self._set_holder(vehicle_id, sample.payload.to_bytes())
            except (ValueError, AttributeError):
                return  # not a holder announcement: the row keeps what it had

    def _ask_holder(self, vehicle_id: str) -> None:
        """Who holds the vehicle now: its announcements tell only of changes."""
        request = json.dumps({"op": "state", "station": FLEET_WATCHER})
        replies = self._session.get(
            control_key(vehicle_id), payload=request, timeout=INFO_TIMEOUT_S
        )
        for reply in replies:
            if reply.ok is not None:
                self._set_holder(vehicle_id, reply.ok.payload.to_bytes())
                return

    def _ask_info(self, vehicle_id: str) -> None:
        try:
            replies = self._session.get(info_key(vehicle_id), timeout=INFO_TIMEOUT_S)
            for reply in replies:
                if reply.ok is not None:
                    info = json.loads(reply.ok.payload.to_bytes())
                    with self._lock:
                        seen = self._entry(vehicle_id)
                        seen.firmware = str(info.get("firmware", "?"))
                        seen.simulated = "model" in info
                    break
            self._ask_holder(vehicle_id)
        except (zenoh.ZError, ValueError, AttributeError):
            return  # the session closed, or the reply is not a JSON object: the row keeps "?"

    def _on_downlink(self, sample: zenoh.Sample) -> None:
        vehicle_id = _vehicle_of(sample.key_expr)
        if not vehicle_id:
            return
        now = self._clock()
        data = sample.payload.to_bytes()
        with self._lock:
            seen = self._entry(vehicle_id)
            seen.last_rx_s = now
            seen.rx_times_s.append(now)
            while seen.rx_times_s and seen.rx_times_s[0] < now - RATE_WINDOW_S:
                seen.rx_times_s.popleft()
            for item in seen.decoder.feed(data):
                if isinstance(item, FullTelemetry):
                    seen.armed = bool(item.values["armed"])

    def rows(self) -> list[FleetRow]:
        """Every vehicle seen so far, by id."""
        now = self._clock()
        with self._lock:
            out = []
            for vehicle_id in sorted(self._seen):
                seen = self._seen[vehicle_id]
                recent = sum(1 for t in seen.rx_times_s if t >= now - RATE_WINDOW_S)
                out.append(
                    FleetRow(
                        vehicle_id=vehicle_id,
                        firmware=seen.firmware,
                        armed=seen.armed,
                        alive=seen.alive,
                        link_age_s=now - seen.last_rx_s,
                        rate_hz=recent / RATE_WINDOW_S,
                        simulated=seen.simulated,
                        holder=seen.holder,
                    )
                )
            return out

    def kill_all(self) -> list[str]:
        """Send KILL to every vehicle listed; returns their ids.

        The stick-down height goes to all; ``VAR 4 = 0`` to those whose firmware has it, or
        whose firmware is not known yet (the thesis firmware has no motors command).
        """
        with self._lock:
            targets = {vid: seen.firmware for vid, seen in self._seen.items()}
        for vehicle_id, firmware in sorted(targets.items()):
            packets = encode(Var.HEIGHT, 254)
            if firmware not in TABLE or capabilities(firmware).has_kill:
                packets += encode(Var.MOTORS, 0)
            self._session.put(uplink_key(vehicle_id), packets)
        return sorted(targets)
