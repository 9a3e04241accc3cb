"""Links to a vehicle: one interface (:class:`Link`), chosen by URL with :func:`open_link`.

- ``serial:///dev/ttyUSB0?baud=115200`` (or a bare ``/dev/...`` path): :class:`SerialLink`
- ``loop://?baud=9600``: pyserial's loopback, what is sent comes back
- ``zenoh://tcp/127.0.0.1:7447?vehicle=sim`` (``&config=FILE``, ``&station=NAME`` optional):
  :class:`ZenohLink`
"""

from __future__ import annotations

from types import MappingProxyType
from urllib.parse import parse_qs, urlsplit

from quadgs.protocol.errors import LinkError
from quadgs.protocol.links.base import Link, LinkState, LinkStats
from quadgs.protocol.links.serial_link import DEFAULT_BAUD, SerialLink
from quadgs.protocol.links.zenoh_keys import DEFAULT_ENDPOINT, DEFAULT_VEHICLE
from quadgs.protocol.links.zenoh_link import ZenohLink

__all__ = ["Link", "LinkState", "LinkStats", "SerialLink", "ZenohLink", "open_link"]

_OPTIONS = MappingProxyType(
    {
        "serial": frozenset({"baud"}),
        "loop": frozenset({"baud"}),
        "zenoh": frozenset({"vehicle", "config", "station"}),
    }
)


def _options(url: str, scheme: str, query: str) -> dict[str, str]:
    parsed = parse_qs(query, keep_blank_values=True)
    unknown = sorted(set(parsed) - _OPTIONS[scheme])
    if unknown:
        raise LinkError(
            f"link {url!r}: unknown option(s) {', '.join(unknown)} "
            f"(a {scheme} link takes {', '.join(sorted(_OPTIONS[scheme]))})"
        )
    return {key: values[-1] for key, values in parsed.items()}


def _baud(url: str, options: dict[str, str]) -> int:
    text = options.get("baud", str(DEFAULT_BAUD))
    if not text.isdigit() or int(text) <= 0:
        raise LinkError(f"link {url!r}: baud must be a positive integer, got {text!r}")
    return int(text)


def open_link(url: str) -> Link:
    """Make the link a URL names (not opened yet: call ``open()`` or use ``with``).

    Parameters
    ----------
    url : str
        See the module docstring.

    Raises
    ------
    LinkError
        An unknown scheme, an unknown option or a bad value.
    """
    if url.startswith("/"):
        url = "serial://" + url
    parts = urlsplit(url)
    scheme = parts.scheme
    if scheme not in _OPTIONS:
        raise LinkError(
            f"link {url!r}: unknown kind {scheme!r} (serial:///dev/..., loop://, zenoh://...)"
        )
    options = _options(url, scheme, parts.query)
    if scheme == "serial":
        device = parts.netloc + parts.path
        if not device:
            raise LinkError(f"link {url!r}: no device, e.g. serial:///dev/ttyUSB0")
        return SerialLink(device, _baud(url, options))
    if scheme == "loop":
        return SerialLink("loop://", _baud(url, options))
    endpoint = (parts.netloc + parts.path) or DEFAULT_ENDPOINT
    return ZenohLink(
        endpoint,
        vehicle_id=options.get("vehicle", DEFAULT_VEHICLE),
        config_file=options.get("config"),
        station=options.get("station"),
    )
