"""MAVLink 2 signing: the key, and which endpoints may go without one.

Pure. A key is 32 bytes. The user gives either 64 hex digits (the key itself) or a passphrase,
whose SHA-256 is the key, as MAVProxy's ``signing setup`` and QGroundControl derive it, so the
same words typed into either give the same key.
"""

from __future__ import annotations

import hashlib
import ipaddress
import re

from quadgs.errors import QuadgsError

#: The default endpoint: where QGroundControl listens on this machine.
DEFAULT_ENDPOINT = "udpout:127.0.0.1:14550"
_KINDS = ("udpout", "udpin", "udp", "tcp", "tcpin")
_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")


class MavlinkEndpointError(QuadgsError, ValueError):
    """An endpoint or signing key the user gave that cannot be used."""


def signing_key(text: str) -> bytes:
    """The 32-byte key for ``text`` (64 hex digits, or a passphrase hashed with SHA-256)."""
    text = text.strip()
    if not text:
        raise MavlinkEndpointError("the MAVLink signing key is empty")
    if _HEX_KEY.fullmatch(text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode("utf-8")).digest()


def host_of(endpoint: str) -> str | None:
    """The host of a network endpoint (``udpout:HOST:PORT``), ``None`` for a serial device.

    Raises
    ------
    MavlinkEndpointError
        A network endpoint without a host and a port 1..65535.
    """
    kind, _, rest = endpoint.partition(":")
    if kind not in _KINDS:
        if endpoint.startswith("/") or endpoint.upper().startswith("COM"):
            return None  # a serial device, e.g. /dev/ttyUSB0 or /dev/ttyUSB0,57600
        raise MavlinkEndpointError(
            f"MAVLink endpoint {endpoint!r}: expected udpout:HOST:PORT, udpin:HOST:PORT, "
            "tcp:HOST:PORT, tcpin:HOST:PORT or a serial device such as /dev/ttyUSB0,57600"
        )
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise MavlinkEndpointError(f"MAVLink endpoint {endpoint!r}: expected {kind}:HOST:PORT")
    return host


def is_loopback(endpoint: str) -> bool:
    """Whether ``endpoint`` stays on this machine (a serial radio never does)."""
    host = host_of(endpoint)
    if host is None:
        return False
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve anywhere


def check_endpoint(endpoint: str, key: bytes | None) -> None:
    """Refuse an endpoint beyond loopback without a signing key (one line for the user)."""
    if key is None and not is_loopback(endpoint):
        raise MavlinkEndpointError(
            f"MAVLink endpoint {endpoint} reaches beyond this machine: set a signing key "
            "(--mavlink-key-file FILE or QUADGS_MAVLINK_KEY) so that only a ground station "
            "with the key can command the vehicle"
        )
