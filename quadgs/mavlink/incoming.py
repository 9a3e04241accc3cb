"""What a MAVLink ground station asks of the vehicle, decoded and checked before anything acts.

Pure: no I/O, time passed in. :func:`decode` turns one received message into a
:class:`Request` (something the station may carry out) or an :class:`Ignored` (with the reason,
which the endpoint logs once per reason). A message that is malformed, out of range, addressed
to another system or simply not handled is never acted on.

Pilot input (docs/mavlink.md):

- ``MANUAL_CONTROL``: ``x`` pitch (forward = nose down), ``y`` roll (right = right wing down),
  both -1000..1000 for +-10 deg; ``z`` 0..1000 is the climb rate as an altitude-hold mode reads
  it: 500 holds the height, 1000 climbs at :data:`CLIMB_MAX_MPS`, 0 descends as fast.
  ``INT16_MAX`` marks an axis the ground station does not use.
- ``RC_CHANNELS_OVERRIDE``: channel 1 roll, 2 pitch (high = nose up), 3 climb rate (1500 holds),
  1000..2000 us; 0 and 65535 leave a channel as it is.
- ``COMMAND_LONG`` ``MAV_CMD_COMPONENT_ARM_DISARM``: param1 1 arms, 0 disarms; param2 21196
  forces the disarm, which is KILL.
- ``CHANGE_OPERATOR_CONTROL``: request (0) or release (1) control: the explicit take-over.

:class:`PilotInput` integrates the climb rate into the height reference and returns the sticks
to centre (roll, pitch) and hold (height) when a ground station's input stops for
:data:`STICK_TIMEOUT_S`. :class:`Heartbeats` notices a ground station whose heartbeats stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

from quadgs.groundstation.control import HEIGHT_REF_RANGE_M, MAX_ANGLE_RAD
from quadgs.mavlink.outgoing import COMPONENT_ID, SYSTEM_ID

#: param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces a disarm (MAVLink's magic number).
FORCE_DISARM = 21196
#: Climb rate of a full MANUAL_CONTROL z or throttle channel [m/s].
CLIMB_MAX_MPS = 0.5
#: |z - 500| below this holds the height (a centred stick is never exactly 500).
Z_DEADBAND = 50
#: A ground station is lost when its heartbeats stop for this long [s] (ArduPilot's default
#: GCS failsafe waits 5 s; the firmware's own failsafe is the backstop).
GCS_TIMEOUT_S = 3.0
#: Without pilot input for this long [s], roll and pitch centre and the height is held.
STICK_TIMEOUT_S = 0.5
#: The longest step the climb-rate integration takes [s]: a stalled loop never jumps.
MAX_STEP_S = 0.1
_UNUSED_AXIS = 32767
_RC_IGNORE = (0, 65535)
_RC_RANGE_US = (1000, 2000)


@dataclass(frozen=True)
class Request:
    """Something a ground station asked; ``system_id`` names it (its controller id)."""

    system_id: int
    component_id: int


@dataclass(frozen=True)
class Arm(Request):
    """Arm (the station's ARM rules decide)."""


@dataclass(frozen=True)
class Disarm(Request):
    """Disarm; ``forced`` (param2 21196) is KILL and always goes through."""

    forced: bool = False


@dataclass(frozen=True)
class Sticks(Request):
    """New pilot input: roll and pitch [rad] and climb rate [m/s]; ``None`` keeps one."""

    roll_ref_rad: float | None = None
    pitch_ref_rad: float | None = None
    climb_mps: float | None = None


@dataclass(frozen=True)
class Control(Request):
    """CHANGE_OPERATOR_CONTROL: ``take`` control (explicit take-over) or release it."""

    take: bool = True


@dataclass(frozen=True)
class Unsupported(Request):
    """A COMMAND_LONG the vehicle does not have: answered MAV_RESULT_UNSUPPORTED."""

    command: int = 0


@dataclass(frozen=True)
class Beat(Request):
    """A ground station's HEARTBEAT."""


@dataclass(frozen=True)
class Ignored:
    """A message the vehicle does not act on, and why (logged once per ``reason``).

    ``reason`` is the same for every message of one kind of fault, so that a flood logs one
    line; ``detail`` is this message's particulars. ``command`` is set when the sender waits
    for a COMMAND_ACK (answered DENIED).
    """

    reason: str
    detail: str = ""
    system_id: int = 0
    component_id: int = 0
    command: int | None = None


def _for_us(target_system: int, target_component: int | None = None) -> bool:
    if target_system not in (0, SYSTEM_ID):
        return False
    return target_component is None or target_component in (0, COMPONENT_ID)


def _axis(value: int, lo: int, hi: int) -> float | None:
    """A MANUAL_CONTROL axis scaled to -1..1 (or ``None`` unused); raises on out of range."""
    if value == _UNUSED_AXIS:
        return None
    if not lo <= value <= hi:
        raise ValueError(f"{value} is outside {lo}..{hi}")
    return value / 1000.0


def climb_of(z: float) -> float:
    """Climb rate [m/s] of a MANUAL_CONTROL z in 0..1 (0.5 holds; a dead band around it)."""
    offset = z * 1000.0 - 500.0
    if abs(offset) < Z_DEADBAND:
        return 0.0
    return offset / 500.0 * CLIMB_MAX_MPS


def _manual_control(msg, src: tuple[int, int]) -> Request | Ignored:
    if msg.target != SYSTEM_ID:
        return Ignored("MANUAL_CONTROL for another system", f"target {msg.target}", *src)
    try:
        x = _axis(msg.x, -1000, 1000)
        y = _axis(msg.y, -1000, 1000)
        z = _axis(msg.z, 0, 1000)
    except ValueError as error:
        return Ignored("MANUAL_CONTROL axis out of range", str(error), *src)
    return Sticks(
        *src,
        roll_ref_rad=None if y is None else y * MAX_ANGLE_RAD,
        pitch_ref_rad=None if x is None else -x * MAX_ANGLE_RAD,
        climb_mps=None if z is None else climb_of(z),
    )


def _rc(value: int) -> float | None:
    """An RC channel [us] as -1..1 about 1500 (``None`` to leave it); raises outside range."""
    if value in _RC_IGNORE:
        return None
    lo, hi = _RC_RANGE_US
    if not lo <= value <= hi:
        raise ValueError(f"{value} us is outside {lo}..{hi}")
    return (value - 1500) / 500.0


def _rc_override(msg, src: tuple[int, int]) -> Request | Ignored:
    if not _for_us(msg.target_system, msg.target_component):
        return Ignored("RC_CHANNELS_OVERRIDE for another system", "", *src)
    try:
        roll, pitch, throttle = (_rc(v) for v in (msg.chan1_raw, msg.chan2_raw, msg.chan3_raw))
    except ValueError as error:
        return Ignored("RC_CHANNELS_OVERRIDE channel out of range", str(error), *src)
    return Sticks(
        *src,
        roll_ref_rad=None if roll is None else roll * MAX_ANGLE_RAD,
        pitch_ref_rad=None if pitch is None else pitch * MAX_ANGLE_RAD,
        climb_mps=None if throttle is None else climb_of((throttle + 1.0) / 2.0),
    )


def _command_long(msg, src: tuple[int, int]) -> Request | Ignored:
    if not _for_us(msg.target_system, msg.target_component):
        return Ignored("COMMAND_LONG for another system", f"target {msg.target_system}", *src)
    if msg.command != mav.MAV_CMD_COMPONENT_ARM_DISARM:
        return Unsupported(*src, command=msg.command)
    if not all(math.isfinite(p) for p in (msg.param1, msg.param2)):
        return Ignored("ARM_DISARM with a non-finite parameter", "", *src, command=msg.command)
    if msg.param1 == 1.0:
        return Arm(*src)
    if msg.param1 == 0.0:
        return Disarm(*src, forced=msg.param2 == FORCE_DISARM)
    return Ignored(
        "ARM_DISARM param1 is neither 1 (arm) nor 0 (disarm)",
        f"param1 {msg.param1:g}",
        *src,
        command=msg.command,
    )


def decode(msg) -> Request | Ignored:
    """What one received pymavlink message asks of the vehicle.

    Parameters
    ----------
    msg : pymavlink MAVLink_message
        As the parser returned it (``BAD_DATA`` included).

    Returns
    -------
    Request or Ignored
    """
    kind = msg.get_type()
    if kind == "BAD_DATA":
        detail = str(getattr(msg, "reason", ""))
        if "signature" in detail.lower():
            return Ignored("unsigned or wrongly signed message refused", detail)
        return Ignored("bad MAVLink data", detail)
    src = (msg.get_srcSystem(), msg.get_srcComponent())
    if kind == "HEARTBEAT":
        if msg.type != mav.MAV_TYPE_GCS:
            return Ignored("HEARTBEAT of a non-ground-station", f"MAV_TYPE {msg.type}", *src)
        return Beat(*src)
    if kind == "MANUAL_CONTROL":
        return _manual_control(msg, src)
    if kind == "RC_CHANNELS_OVERRIDE":
        return _rc_override(msg, src)
    if kind == "COMMAND_LONG":
        return _command_long(msg, src)
    if kind == "CHANGE_OPERATOR_CONTROL":
        if msg.target_system != SYSTEM_ID or msg.control_request not in (0, 1):
            return Ignored("CHANGE_OPERATOR_CONTROL not understood", "", *src)
        return Control(*src, take=msg.control_request == 0)
    return Ignored(f"{kind} is not handled", "", *src)


class Heartbeats:
    """When each ground station was last heard, and which ones went silent.

    Parameters
    ----------
    timeout_s : float
        Silence [s] after which a ground station is lost.
    """

    def __init__(self, timeout_s: float = GCS_TIMEOUT_S) -> None:
        self.timeout_s = timeout_s
        self._last_s: dict[int, float] = {}

    def beat(self, system_id: int, now_s: float) -> None:
        """``system_id`` sent a heartbeat (or took control: it then has a timeout to beat)."""
        self._last_s[system_id] = now_s

    def lost(self, now_s: float) -> list[int]:
        """The ground stations silent for longer than the timeout (each reported once)."""
        gone = [s for s, t in self._last_s.items() if now_s - t > self.timeout_s]
        for system_id in gone:
            del self._last_s[system_id]
        return gone


@dataclass(frozen=True)
class Setpoints:
    """What the pilot input makes of the sticks now: roll, pitch [rad], height [m]."""

    roll_ref_rad: float
    pitch_ref_rad: float
    height_ref_m: float


class PilotInput:
    """A ground station's sticks: the climb rate integrated into the height reference.

    Call :meth:`set` with each :class:`Sticks`, and :meth:`step` often (20 Hz); both take
    the current height reference, which other pilots or KILL may have changed meanwhile.
    """

    def __init__(self) -> None:
        self._roll_rad = 0.0
        self._pitch_rad = 0.0
        self._climb_mps = 0.0
        self._last_input_s: float | None = None
        self._last_step_s: float | None = None

    def set(self, sticks: Sticks, now_s: float) -> None:
        """New input from the ground station in control."""
        if sticks.roll_ref_rad is not None:
            self._roll_rad = sticks.roll_ref_rad
        if sticks.pitch_ref_rad is not None:
            self._pitch_rad = sticks.pitch_ref_rad
        if sticks.climb_mps is not None:
            self._climb_mps = sticks.climb_mps
        if self._last_input_s is None:
            self._last_step_s = now_s
        self._last_input_s = now_s

    def step(self, now_s: float, height_ref_m: float) -> Setpoints | None:
        """The setpoints now, or ``None`` when no input is live (nothing to change).

        After :data:`STICK_TIMEOUT_S` without input, one last :class:`Setpoints` centres roll
        and pitch and holds the height; then ``None`` until the next input.
        """
        if self._last_input_s is None or self._last_step_s is None:
            return None
        dt_s = min(max(now_s - self._last_step_s, 0.0), MAX_STEP_S)
        self._last_step_s = now_s
        lo, hi = HEIGHT_REF_RANGE_M
        if now_s - self._last_input_s > STICK_TIMEOUT_S:
            self.reset()
            return Setpoints(0.0, 0.0, height_ref_m)
        height = min(max(height_ref_m + self._climb_mps * dt_s, lo), hi)
        return Setpoints(self._roll_rad, self._pitch_rad, height)

    def reset(self) -> None:
        """Forget the input (control lost or handed over)."""
        self._roll_rad = self._pitch_rad = self._climb_mps = 0.0
        self._last_input_s = None
        self._last_step_s = None
