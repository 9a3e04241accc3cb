"""One controller per vehicle, decided at the vehicle: which station's uplink bytes go through.

Pure bookkeeping with the time passed in (no I/O, no threads); the zenoh side that feeds it is
:mod:`quadgs.protocol.links.zenoh_control`. A station *claims* a vehicle: it is granted when
nobody holds the vehicle, or when it asks to *take* it (taking over is always explicit). The
holder's uplink passes unchanged. Anyone else's uplink is cut down to its KILL packets
(``VAR 4 = 0``, and ``VAR 3`` at the stick-down height, the only kill the thesis firmware has),
so KILL from any station always works while its setpoints, ARM, heartbeats and telemetry
requests are dropped. With nobody holding, every uplink passes, as before arbitration existed
(a station or tool that never claims still flies a vehicle nobody has claimed).

A holder is dropped when its liveliness token goes (a crashed or frozen station, within its
session's lease), when it releases, or when its token was never seen within
:data:`TOKEN_GRACE_S` of the grant (a station that died between its claim and its token).

The station names come from the stations themselves (zenoh attachments on the uplink). Every
station shares one role's credentials, so this arbitrates between honest stations; it does
not stop a holder of the station credentials from posing as another station
(docs/security.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from quadgs.protocol.uplink import (
    MOTORS_KILL,
    Packet,
    UplinkDecoder,
    Var,
    height_ref_to_value,
)

#: A holder whose liveliness token has not been seen this long after the grant is dropped [s].
TOKEN_GRACE_S = 1.0
#: KILL where the firmware has a motors command (v2: ``VAR 4 = 0``).
MOTORS_KILL_PACKET = Packet(int(Var.MOTORS), MOTORS_KILL)
#: The stick-down height: the only KILL of a firmware without one (thesis), or of a vehicle
#: whose firmware the gate does not know (a serial bridge).
STICK_DOWN_PACKET = Packet(int(Var.HEIGHT), height_ref_to_value(0.0))


@dataclass(frozen=True)
class ClaimReply:
    """The vehicle's answer to a claim, take or release.

    Attributes
    ----------
    granted : bool
        Whether the asking station holds the vehicle now (for a release: whether it let go).
    holder : str or None
        Who holds the vehicle after the request.
    reason : str
        In words, for the pilot.
    """

    granted: bool
    holder: str | None
    reason: str


@dataclass
class _Filtered:
    """Per non-holding sender: its stream's decoder, so KILL is found in any chunking."""

    decoder: UplinkDecoder = field(default_factory=UplinkDecoder)


class ControlGate:
    """Who may command one vehicle (see the module docstring); not thread-safe on its own.

    Parameters
    ----------
    has_kill : bool or None
        The vehicle's firmware has a motors command (then only ``VAR 4 = 0`` is a foreign
        station's KILL); False: the stick-down height is; None (not known): both are.
    """

    def __init__(self, has_kill: bool | None = None) -> None:
        kills = {
            True: {MOTORS_KILL_PACKET},
            False: {STICK_DOWN_PACKET},
            None: {MOTORS_KILL_PACKET, STICK_DOWN_PACKET},
        }
        self._kills = frozenset(kills[has_kill])
        self._holder: str | None = None
        self._granted_s = 0.0
        self._tokens: set[str] = set()
        self._filtered: dict[str | None, _Filtered] = {}
        #: Uplink packets dropped because their sender did not hold the vehicle.
        self.dropped_packets = 0
        #: KILL packets let through from a sender that did not hold the vehicle.
        self.foreign_kills = 0

    @property
    def holder(self) -> str | None:
        """The station that holds the vehicle, or None."""
        return self._holder

    def _expire(self, now_s: float) -> None:
        holder = self._holder
        unseen = holder is not None and holder not in self._tokens
        if unseen and now_s - self._granted_s > TOKEN_GRACE_S:
            self._holder = None

    def claim(self, station: str, take: bool, now_s: float) -> ClaimReply:
        """``station`` asks to hold the vehicle; ``take`` takes it from another holder.

        Parameters
        ----------
        station : str
            The asking station's name.
        take : bool
            Take the vehicle even if another station holds it (an explicit take-over).
        now_s : float
            The current time [s].
        """
        self._expire(now_s)
        previous = self._holder
        if previous == station:
            return ClaimReply(True, station, "this station already holds the vehicle")
        if previous is not None and not take:
            return ClaimReply(False, previous, f"station {previous} holds the vehicle")
        self._holder = station
        self._granted_s = now_s
        self._filtered.pop(station, None)
        if previous is None:
            return ClaimReply(True, station, "granted: nobody held the vehicle")
        return ClaimReply(True, station, f"taken over from station {previous}")

    def release(self, station: str) -> ClaimReply:
        """``station`` lets go of the vehicle (nothing happens if it did not hold it)."""
        if self._holder != station:
            return ClaimReply(False, self._holder, "this station did not hold the vehicle")
        self._holder = None
        return ClaimReply(True, None, "released")

    def token(self, station: str, present: bool) -> bool:
        """A station's controller token appeared or went; returns whether the holder changed."""
        if present:
            self._tokens.add(station)
            return False
        self._tokens.discard(station)
        if self._holder == station:
            self._holder = None
            return True
        return False

    def state(self, now_s: float) -> str | None:
        """The holder after dropping one whose token never came [s]."""
        self._expire(now_s)
        return self._holder

    def filter(self, station: str | None, data: bytes, now_s: float) -> bytes:
        """The part of ``data`` from ``station`` (None: unnamed) that reaches the vehicle.

        Parameters
        ----------
        station : str or None
            The sender's name, from the sample's attachment.
        data : bytes
            Uplink bytes, any chunking.
        now_s : float
            The current time [s].

        Returns
        -------
        bytes
            ``data`` unchanged from the holder, or with nobody holding; otherwise only its
            KILL packets, encoded again.
        """
        self._expire(now_s)
        if self._holder is None or station == self._holder:
            return data
        stream = self._filtered.get(station)
        if stream is None:
            stream = self._filtered[station] = _Filtered()
        kept = []
        for packet in stream.decoder.feed(data):
            if packet in self._kills:
                kept.append(packet)
            else:
                self.dropped_packets += 1
        self.foreign_kills += len(kept)
        return b"".join(p.to_bytes() for p in kept)
