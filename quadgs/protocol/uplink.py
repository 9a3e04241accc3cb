"""The uplink: 3-byte packets from the ground station to the vehicle (PROTOCOL.md, thesis A.4).

A packet is ``255, VAR, VALUE`` with VAR and VALUE in 0..254; 255 is only ever the start
byte, which is what lets a receiver find its way back into step after garbage. The firmware
turns VALUE into ``D = (VALUE - 127) / 12.7``, D in [-10, 10], and D into a setpoint.

Rounding: every mapping from a real number to VALUE rounds half up (``floor(x + 0.5)``),
so ``axis_to_value(0.5) == 191``, not Python's banker's 190, and clips to 0..254.

Pure: no I/O, no threads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import IntEnum

from quadgs.protocol.errors import ProtocolError
from quadgs.protocol.firmwares import FirmwareName, capabilities

START_BYTE = 255
MAX_VALUE = 254
MID_VALUE = 127
VALUE_PER_D = 12.7
D_MAX = 10.0

MOTORS_KILL = 0
MOTORS_ARM = 1
PROFILE_BASIC = 0
PROFILE_FULL = 1
DIVIDER_MIN = 1
DIVIDER_MAX = 50


class Var(IntEnum):
    """The VAR byte: what a packet sets (PROTOCOL.md's table; 4..7 only in v2)."""

    ROLL = 1
    PITCH = 2
    HEIGHT = 3
    MOTORS = 4
    HEARTBEAT = 5
    PROFILE = 6
    DIVIDER = 7


@dataclass(frozen=True)
class Packet:
    """One uplink packet.

    Parameters
    ----------
    var : int
        The VAR byte, 0..254 (a :class:`Var` or any other value, which firmwares ignore).
    value : int
        The VALUE byte, 0..254.
    """

    var: int
    value: int

    def __post_init__(self) -> None:
        for name, byte in (("VAR", self.var), ("VALUE", self.value)):
            if not isinstance(byte, int) or not 0 <= byte <= MAX_VALUE:
                raise ProtocolError(f"uplink {name} must be an integer in 0..254, got {byte!r}")

    def to_bytes(self) -> bytes:
        """The three bytes on the wire: ``255, VAR, VALUE``."""
        return bytes((START_BYTE, int(self.var), int(self.value)))


def encode(var: int, value: int) -> bytes:
    """The three bytes of the packet ``(var, value)``; raises ProtocolError out of 0..254."""
    return Packet(int(var), int(value)).to_bytes()


def _finite(x: float, what: str) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise ProtocolError(f"{what} must be a finite number, got {x!r}")
    return x


def _round_to_value(x: float) -> int:
    return min(MAX_VALUE, max(0, math.floor(x + 0.5)))


def axis_to_value(axis: float) -> int:
    """VALUE of a stick axis: ``round(127 + 127 a)``.

    Parameters
    ----------
    axis : float
        Stick deflection [-], in [-1, 1]; clipped to that range.

    Returns
    -------
    int
        VALUE in 0..254.
    """
    a = min(1.0, max(-1.0, _finite(axis, "stick axis")))
    return _round_to_value(MID_VALUE + MID_VALUE * a)


def value_to_axis(value: int) -> float:
    """Stick axis [-] in [-1, 1] of a VALUE (the inverse of :func:`axis_to_value`)."""
    return (_checked_value(value) - MID_VALUE) / MID_VALUE


def _checked_value(value: int) -> int:
    if not 0 <= value <= MAX_VALUE:
        raise ProtocolError(f"uplink VALUE must be in 0..254, got {value!r}")
    return int(value)


def value_to_d(value: int) -> float:
    """The firmware's ``D = (VALUE - 127) / 12.7`` [-], in [-10, 10]."""
    return (_checked_value(value) - MID_VALUE) / VALUE_PER_D


def d_to_value(d: float) -> int:
    """VALUE whose D is nearest to ``d`` [-] (clipped to [-10, 10])."""
    return _round_to_value(MID_VALUE + VALUE_PER_D * _finite(d, "D"))


def height_ref_to_value(height_ref_m: float) -> int:
    """VALUE of a VAR 3 packet that commands the height ``height_ref_m``.

    The firmware computes ``Throttle = -D/100*5`` and ``h_ref = 0.5 + Throttle``, that is
    ``h_ref = 0.5 - D/20``: VALUE 254 (stick fully down) is 0 m, VALUE 0 is 1.0 m.

    Parameters
    ----------
    height_ref_m : float
        Height setpoint [m], clipped to [0, 1].

    Returns
    -------
    int
        VALUE in 0..254.
    """
    h = min(1.0, max(0.0, _finite(height_ref_m, "height setpoint")))
    return d_to_value((0.5 - h) * 20.0)


def value_to_height_ref(value: int) -> float:
    """Height setpoint [m] the firmware derives from a VAR 3 VALUE (``0.5 - D/20``)."""
    return 0.5 + throttle_of(value)


def throttle_of(value: int) -> float:
    """The firmware's ``Throttle = -D/100*5`` [m] of a VAR 3 VALUE."""
    return -value_to_d(value) / 100.0 * 5.0


def roll_ref_to_value(roll_ref_rad: float) -> int:
    """VALUE of a VAR 1 packet for the roll setpoint [rad] (``phi_ref = D deg``, +-10 deg)."""
    return d_to_value(math.degrees(_finite(roll_ref_rad, "roll setpoint")))


def pitch_ref_to_value(pitch_ref_rad: float) -> int:
    """VALUE of a VAR 2 packet for the pitch setpoint [rad] (``theta_ref = -D deg``)."""
    return d_to_value(-math.degrees(_finite(pitch_ref_rad, "pitch setpoint")))


def kill_packet() -> bytes:
    """VAR 4 VALUE 0: stop the motors at once, latched (v2)."""
    return encode(Var.MOTORS, MOTORS_KILL)


def arm_packet() -> bytes:
    """VAR 4 VALUE 1: arm, accepted by v2 only while ``h_ref <= 0.05`` m."""
    return encode(Var.MOTORS, MOTORS_ARM)


def heartbeat_packet(counter: int) -> bytes:
    """VAR 5 with ``counter`` modulo 255 (v2 only needs some valid packet each second)."""
    return encode(Var.HEARTBEAT, int(counter) % (MAX_VALUE + 1))


def profile_packet(profile: int) -> bytes:
    """VAR 6: select the telemetry profile, :data:`PROFILE_BASIC` or :data:`PROFILE_FULL`."""
    if profile not in (PROFILE_BASIC, PROFILE_FULL):
        raise ProtocolError(f"telemetry profile must be 0 (basic) or 1 (full), got {profile!r}")
    return encode(Var.PROFILE, profile)


def divider_packet(divider: int) -> bytes:
    """VAR 7: send telemetry every ``divider``-th tick, 1..50."""
    if not isinstance(divider, int) or not DIVIDER_MIN <= divider <= DIVIDER_MAX:
        raise ProtocolError(f"telemetry divider must be an integer in 1..50, got {divider!r}")
    return encode(Var.DIVIDER, divider)


class UplinkDecoder:
    """Streaming decoder: bytes in any chunks in, packets out.

    Every 255 starts a packet, even in the middle of one (the interrupted bytes are dropped),
    so the packets yielded are exactly the places in the stream where a 255 is followed by
    two bytes below 255, wherever the chunk boundaries fall. Without a checksum a 255 in
    garbage followed by two such bytes cannot be told from a packet; a packet whose own three
    bytes arrive intact is always yielded, whatever came before it.

    Attributes
    ----------
    packets : int
        Packets yielded so far.
    dropped_bytes : int
        Bytes that belonged to no packet (garbage, interrupted packets).
    """

    def __init__(self) -> None:
        self.packets = 0
        self.dropped_bytes = 0
        self._pending = b""

    @property
    def pending(self) -> int:
        """Bytes held for a packet not complete yet (0..2)."""
        return len(self._pending)

    def feed(self, data: bytes) -> list[Packet]:
        """Decode the next chunk of the stream; never raises on any bytes."""
        buf = self._pending + bytes(data)
        self._pending = b""
        out: list[Packet] = []
        i = 0
        n = len(buf)
        while i < n:
            j = buf.find(START_BYTE, i)
            if j < 0:
                self.dropped_bytes += n - i
                break
            self.dropped_bytes += j - i
            if j + 1 < n and buf[j + 1] == START_BYTE:
                self.dropped_bytes += 1
                i = j + 1
                continue
            if j + 2 >= n:
                self._pending = buf[j:]
                break
            if buf[j + 2] == START_BYTE:
                self.dropped_bytes += 2
                i = j + 2
                continue
            out.append(Packet(buf[j + 1], buf[j + 2]))
            i = j + 3
        self.packets += len(out)
        return out


@dataclass(frozen=True)
class Setpoints:
    """The setpoints a firmware holds (thesis A.4: D_Fi, D_Teta, Throttle).

    Parameters
    ----------
    roll_ref_rad : float
        Roll setpoint [rad].
    pitch_ref_rad : float
        Pitch setpoint [rad].
    throttle_m : float
        Height offset [m]; the height setpoint is ``0.5 + throttle_m``.
    """

    roll_ref_rad: float = 0.0
    pitch_ref_rad: float = 0.0
    throttle_m: float = 0.0

    @property
    def height_ref_m(self) -> float:
        """Height setpoint [m]: ``0.5 + Throttle``."""
        return 0.5 + self.throttle_m


def apply_setpoint(setpoints: Setpoints, packet: Packet, firmware: FirmwareName) -> Setpoints:
    """What a firmware makes of one packet's VAR 1..3; any other VAR leaves the setpoints.

    Parameters
    ----------
    setpoints : Setpoints
        Before the packet.
    packet : Packet
        The packet received.
    firmware : str
        A name of :data:`~quadgs.protocol.firmwares.TABLE`. ``thesis``: ``case 1`` has no
        ``break``, so a roll packet also sets the pitch setpoint to ``-D`` deg. ``v2``: each
        VAR sets only its own setpoint.

    Returns
    -------
    Setpoints
        After the packet.
    """
    roll_sets_pitch = capabilities(firmware).roll_sets_pitch
    d = value_to_d(packet.value)
    angle_rad = d * math.pi / 180.0
    if packet.var == Var.ROLL:
        if roll_sets_pitch:
            return replace(setpoints, roll_ref_rad=angle_rad, pitch_ref_rad=-angle_rad)
        return replace(setpoints, roll_ref_rad=angle_rad)
    if packet.var == Var.PITCH:
        return replace(setpoints, pitch_ref_rad=-angle_rad)
    if packet.var == Var.HEIGHT:
        return replace(setpoints, throttle_m=-d / 100.0 * 5.0)
    return setpoints
