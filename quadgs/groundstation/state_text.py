"""What the page says about the vehicle's state, honestly: a state it cannot see is history.

When the link is down, or no telemetry has come for :data:`STALE_S`, the armed state shown
is the last one seen, and the page says so and since when ("link down 3 s: last seen
ARMED"), instead of showing ARMED as if it were now. Pure functions of a
:class:`~groundstation.station.StationStatus`.
"""

from __future__ import annotations

from quadgs.groundstation.control import describe_controller
from quadgs.groundstation.station import StationStatus

#: Telemetry older than this [s] is not the vehicle's present state (lines come at 50 Hz).
STALE_S = 0.5


def armed_text(status: StationStatus) -> tuple[str, str]:
    """The armed badge: its text and its kind (``"armed"``, ``"disarmed"``, ``"unknown"``).

    A kind of ``"unknown"`` is shown grey: the vehicle's present state is not known.
    """
    if status.armed is None:
        return "armed ?", "unknown"
    word = "ARMED" if status.armed else "disarmed"
    if status.link_state != "UP":
        down = status.link_down_s
        since = "" if down is None else f" {down:.0f} s"
        return f"link {status.link_state.lower()}{since}: last seen {word}", "unknown"
    age = status.last_line_age_s
    if age is not None and age > STALE_S:
        return f"no telemetry {age:.0f} s: last seen {word}", "unknown"
    return word, "armed" if status.armed else "disarmed"


def control_text(me: str | int, holder: str | int | None) -> str:
    """Which tab flies, said to tab ``me``."""
    if holder is None:
        return f"nobody flies (you are tab {me})"
    if holder == me:
        return f"you fly (tab {me})"
    return f"{describe_controller(holder)} flies; you are tab {me}, watching"
