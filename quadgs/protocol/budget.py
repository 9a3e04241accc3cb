"""Link budget: how many bytes per second a telemetry profile needs, and the divider that
keeps a serial link under 80 % of its baud rate.

A byte costs 10 bits on an 8N1 line (start bit, 8 data bits, stop bit). Line lengths are the
real output of :mod:`quadgs.protocol.downlink`'s formatters on a worst-case tick (every value
negative, at its widest), so the figures are upper bounds.

Pure: no I/O, no threads.
"""

from __future__ import annotations

from types import MappingProxyType

from quadgs.protocol.downlink import (
    FULL_FIELDS,
    format_basic,
    format_fields_header,
    format_full,
)
from quadgs.protocol.errors import ProtocolError
from quadgs.protocol.uplink import DIVIDER_MAX, DIVIDER_MIN, PROFILE_BASIC, PROFILE_FULL

BITS_PER_BYTE = 10
TICK_RATE_HZ = 50.0
MAX_USE = 0.8
HEADER_PERIOD_S = 5.0
"""The v2 firmware repeats the ``#fields`` line every 5 s (PROTOCOL.md)."""

PROFILES = MappingProxyType({"basic": PROFILE_BASIC, "full": PROFILE_FULL})

_WORST_FULL = MappingProxyType(
    {
        "t_ms": 99_999_999,  # 27 hours of millis()
        "armed": 1,
        "phi": -3.1416,
        "theta": -1.5708,
        "psi": -3.1416,
        "z": -10.0,
        "w": -10.0,
        "p": -10.0,
        "q": -10.0,
        "r": -10.0,
        "ax": -20.0,
        "ay": -20.0,
        "az": -20.0,
        "heading": 359,
        "pwm1": 2000,
        "pwm2": 2000,
        "pwm3": 2000,
        "pwm4": 2000,
        "phi_ref": -0.1745,
        "theta_ref": -0.1745,
        "z_ref": 1.0,
    }
)


def _profile(profile: str | int) -> int:
    if profile in PROFILES:
        return PROFILES[profile]  # type: ignore[index]
    if profile in (PROFILE_BASIC, PROFILE_FULL):
        return int(profile)
    raise ProtocolError(f"unknown telemetry profile {profile!r} (basic, full, 0 or 1)")


def line_bytes(profile: str | int) -> int:
    """Bytes of one worst-case telemetry line of ``profile``, line end included."""
    if _profile(profile) == PROFILE_BASIC:
        return len(format_basic(-10.0, -10.0))
    return len(format_full(_WORST_FULL))


def bytes_per_second(profile: str | int, rate_hz: float = TICK_RATE_HZ) -> float:
    """Downlink bytes per second [B/s] of ``profile`` sent at ``rate_hz`` [Hz].

    The full profile includes its ``#fields`` line, once every 5 s.
    """
    if rate_hz < 0:
        raise ProtocolError(f"telemetry rate must be >= 0 Hz, got {rate_hz}")
    rate = line_bytes(profile) * rate_hz
    if _profile(profile) == PROFILE_FULL:
        rate += len(format_fields_header(FULL_FIELDS)) / HEADER_PERIOD_S
    return rate


def link_use(baud: int, bytes_per_s: float) -> float:
    """Fraction [-] of an 8N1 serial link of ``baud`` [bit/s] that ``bytes_per_s`` takes."""
    if baud <= 0:
        raise ProtocolError(f"baud rate must be positive, got {baud}")
    return bytes_per_s * BITS_PER_BYTE / baud


def divider_for_baud(
    baud: int, profile: str | int, rate_hz: float = TICK_RATE_HZ, max_use: float = MAX_USE
) -> int:
    """Smallest telemetry divider (1..50) that keeps the downlink under ``max_use`` of ``baud``.

    Parameters
    ----------
    baud : int
        Serial rate [bit/s], 8N1.
    profile : str or int
        ``"basic"``/``"full"`` or :data:`PROFILE_BASIC`/:data:`PROFILE_FULL`.
    rate_hz : float
        Firmware tick rate [Hz]; a divider ``n`` sends every ``n``-th tick.
    max_use : float
        Largest fraction of the link to fill.

    Raises
    ------
    ProtocolError
        If even a divider of 50 does not fit.
    """
    for divider in range(DIVIDER_MIN, DIVIDER_MAX + 1):
        if link_use(baud, bytes_per_second(profile, rate_hz / divider)) <= max_use:
            return divider
    raise ProtocolError(
        f"the {profile} profile does not fit in {max_use:.0%} of {baud} baud "
        f"even at 1/{DIVIDER_MAX} of {rate_hz:g} Hz"
    )
