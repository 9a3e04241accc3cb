"""Pure: what a message from the page's own pilot script (gamepad, on-screen stick, held keys)
asks the station to do.

The script (``assets/pilot.js``) reads the browser's Gamepad API, applies the pilot's mapping,
deadband, expo and rates (kept per pad in the browser's ``localStorage``) and sends JSON at
about 20 Hz over :mod:`~quadgs.groundstation.pilot_socket`. This module turns one message and
the sticks now in force into the station's new sticks, or into ARM, KILL or "pilot lost":

- ``{"sticks": {"roll_deg", "pitch_deg", "climb_mps", "height_m", "down"}}``: roll and pitch
  setpoints; a climb rate [m/s] integrated into the height reference (a released, centred
  stick holds the height, as an altitude-hold mode does) unless ``height_m`` is given (an
  axis mapped as absolute: a throttle lever whose position is the height reference);
  ``down`` says the height stick is fully down.
- ``{"arm": true, "down": bool}``: ARM, refused unless the height stick is fully down.
- ``{"kill": true}``: KILL (any tab).
- ``{"lost": "why"}``: the pad went away mid-flight; treated as a closed tab.
- ``{"frames": {"sent": n, "drawn": m, "span_s": s}}``: of the instrument frames the page
  received over its last ``span_s`` [s], how many it drew (any tab; see
  :mod:`~quadgs.groundstation.scene_rate`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadgs.groundstation.control import HEIGHT_REF_RANGE_M, MAX_ANGLE_RAD, Sticks

#: Fastest climb or descent the pilot script may ask for [m/s].
MAX_CLIMB_MPS = 1.0
#: A climb rate is integrated over at most this long [s] per message: a message after a gap
#: must not jump the height reference, yet a page slowed by load (4 Hz) still climbs.
MAX_STEP_S = 0.25


class PilotMessageError(ValueError):
    """A message the pilot script should never send (wrong shape, not finite)."""


@dataclass(frozen=True)
class StickInput:
    """One sticks message, in physical units, limited to what the uplink carries."""

    roll_rad: float
    pitch_rad: float
    climb_mps: float
    height_m: float | None
    down: bool


@dataclass(frozen=True)
class Arm:
    """ARM, with whether the height stick was fully down when the button went down."""

    down: bool


@dataclass(frozen=True)
class Kill:
    """KILL."""


@dataclass(frozen=True)
class Lost:
    """The pad disconnected (or the script stopped seeing it)."""

    why: str


@dataclass(frozen=True)
class FrameReport:
    """The page's instrument frames per second over its last report's span."""

    sent_fps: float
    drawn_fps: float


PilotRequest = StickInput | Arm | Kill | Lost | FrameReport


def _number(values: dict, key: str, low: float, high: float) -> float:
    value = values.get(key, 0.0)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise PilotMessageError(f"{key} must be a finite number, got {value!r}")
    return min(max(float(value), low), high)


def parse(message: object) -> PilotRequest:
    """The request a decoded JSON ``message`` makes; :class:`PilotMessageError` if malformed."""
    if not isinstance(message, dict):
        raise PilotMessageError(f"a message is a JSON object, got {type(message).__name__}")
    if message.get("kill") is True:
        return Kill()
    if message.get("arm") is True:
        return Arm(down=message.get("down") is True)
    if isinstance(message.get("lost"), str):
        return Lost(message["lost"][:200])
    frames = message.get("frames")
    if isinstance(frames, dict):
        span_s = _number(frames, "span_s", 0.0, 60.0)
        if span_s <= 0.0:
            raise PilotMessageError("a frames report needs a positive span_s")
        return FrameReport(
            sent_fps=_number(frames, "sent", 0.0, 1e4) / span_s,
            drawn_fps=_number(frames, "drawn", 0.0, 1e4) / span_s,
        )
    sticks = message.get("sticks")
    if not isinstance(sticks, dict):
        raise PilotMessageError(f"unknown message with keys {sorted(message)[:5]}")
    max_deg = math.degrees(MAX_ANGLE_RAD)
    height = None
    if sticks.get("height_m") is not None:
        height = _number(sticks, "height_m", *HEIGHT_REF_RANGE_M)
    return StickInput(
        roll_rad=math.radians(_number(sticks, "roll_deg", -max_deg, max_deg)),
        pitch_rad=math.radians(_number(sticks, "pitch_deg", -max_deg, max_deg)),
        climb_mps=_number(sticks, "climb_mps", -MAX_CLIMB_MPS, MAX_CLIMB_MPS),
        height_m=height,
        down=sticks.get("down") is True,
    )


def next_sticks(current: Sticks, request: StickInput, step_s: float) -> Sticks:
    """The sticks after ``request``, ``step_s`` [s] after the previous sticks message.

    The height reference follows the absolute axis if one is mapped, otherwise it moves at
    the climb rate for at most :data:`MAX_STEP_S`.
    """
    if request.height_m is not None:
        height = request.height_m
    else:
        height = current.height_ref_m + request.climb_mps * min(max(step_s, 0.0), MAX_STEP_S)
    return Sticks(request.roll_rad, request.pitch_rad, height).clamped()
