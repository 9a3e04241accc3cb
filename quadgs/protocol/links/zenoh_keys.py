"""Zenoh key expressions of PROTOCOL.md and a safe session configuration.

``zenoh_config`` never lets a session listen on every interface (zenoh's default): it
listens only where asked, turns multicast and gossip scouting off, and connects only to the
endpoints given, retrying in the background so a station may start before its vehicle. Given
a ``role`` it authenticates as that role and, when it listens, admits only quadgs's roles to
their keys (:mod:`quadgs.protocol.links.zenoh_trust`); a role's session refuses plain ``tcp/``
to another host (``tls/`` instead, :mod:`quadgs.protocol.links.zenoh_tls`).
"""

from __future__ import annotations

import ipaddress
import json
import re
from collections.abc import Sequence

import zenoh

from quadgs.protocol.errors import LinkError
from quadgs.protocol.links.zenoh_tls import tls_settings
from quadgs.protocol.links.zenoh_trust import Trust, access_control, load_trust, usrpwd

KEY_PREFIX = "quad"
DEFAULT_VEHICLE = "sim"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
MODES = ("peer", "client", "router")
_VEHICLE_ID = re.compile(r"[A-Za-z0-9_.-]+")
_RETRY_PERIOD_MS = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}


def _check_vehicle(vehicle_id: str) -> str:
    if not isinstance(vehicle_id, str) or not _VEHICLE_ID.fullmatch(vehicle_id):
        raise LinkError(
            f"vehicle id {vehicle_id!r} must be letters, digits, '_', '.' or '-' "
            "(it becomes part of a zenoh key)"
        )
    return vehicle_id


def vehicle_key(vehicle_id: str, leaf: str) -> str:
    """``quad/<vehicle>/<leaf>``."""
    return f"{KEY_PREFIX}/{_check_vehicle(vehicle_id)}/{leaf}"


def uplink_key(vehicle_id: str = DEFAULT_VEHICLE) -> str:
    """Station -> vehicle: raw uplink bytes."""
    return vehicle_key(vehicle_id, "uplink")


def downlink_key(vehicle_id: str = DEFAULT_VEHICLE) -> str:
    """Vehicle -> station: raw downlink bytes."""
    return vehicle_key(vehicle_id, "downlink")


def truth_key(vehicle_id: str = DEFAULT_VEHICLE) -> str:
    """Simulated vehicle -> anyone: JSON ground truth per tick."""
    return vehicle_key(vehicle_id, "truth")


def info_key(vehicle_id: str = DEFAULT_VEHICLE) -> str:
    """Queryable: JSON vehicle id, firmware, model."""
    return vehicle_key(vehicle_id, "info")


def alive_key(vehicle_id: str = DEFAULT_VEHICLE) -> str:
    """Liveliness token, present while the vehicle runs."""
    return vehicle_key(vehicle_id, "alive")


def check_station(station: str) -> str:
    """A station's name as it may appear in a key (the same characters as a vehicle id)."""
    if not isinstance(station, str) or not _VEHICLE_ID.fullmatch(station):
        raise LinkError(
            f"station name {station!r} must be letters, digits, '_', '.' or '-' "
            "(it becomes part of a zenoh key)"
        )
    return station


def control_key(vehicle_id: str = DEFAULT_VEHICLE) -> str:
    """Queryable of the vehicle: a station claims, takes, releases or asks who holds it."""
    return vehicle_key(vehicle_id, "control")


def controller_key(vehicle_id: str = DEFAULT_VEHICLE) -> str:
    """Vehicle -> stations: JSON ``{"holder": name or null}`` whenever the holder changes."""
    return vehicle_key(vehicle_id, "controller")


def controller_token_key(vehicle_id: str, station: str = "*") -> str:
    """Liveliness token a station holds while it claims the vehicle (``*``: any station)."""
    if station != "*":
        check_station(station)
    return vehicle_key(vehicle_id, f"controller/{station}")


def _endpoints(value: str | Sequence[str] | None, what: str) -> list[str]:
    if value is None:
        return []
    items = [value] if isinstance(value, str) else list(value)
    for item in items:
        if not isinstance(item, str) or "/" not in item:
            raise LinkError(
                f"{what} endpoint {item!r} is not a zenoh endpoint like {DEFAULT_ENDPOINT}"
            )
    return items


def _local_host(host: str) -> bool:
    host = host.strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: assume it is another machine


def _check_stays_local(endpoints: Sequence[str]) -> None:
    """A plain ``tcp/``/``udp/`` endpoint must be loopback: elsewhere it is ``tls/``."""
    for endpoint in endpoints:
        protocol, _, address = endpoint.partition("/")
        if protocol not in ("tcp", "udp"):
            continue
        host = address.rsplit(":", 1)[0]
        if not _local_host(host):
            raise LinkError(
                f"zenoh endpoint {endpoint} leaves this host unencrypted: "
                f"use tls/{address} (quadgs's certificates are made on first use)"
            )


def _uses_tls(endpoints: Sequence[str]) -> bool:
    return any(endpoint.startswith(("tls/", "quic/")) for endpoint in endpoints)


def zenoh_config(
    listen: str | Sequence[str] | None = None,
    connect: str | Sequence[str] | None = None,
    mode: str = "peer",
    config_file: str | None = None,
    lease_ms: int | None = None,
    role: str | None = None,
    trust: Trust | None = None,
) -> zenoh.Config:
    """A zenoh configuration that listens and connects only where told.

    Parameters
    ----------
    listen : str or sequence of str, optional
        Endpoints to listen on, e.g. ``"tcp/127.0.0.1:7447"``; none by default.
    connect : str or sequence of str, optional
        Endpoints to connect to; retried in the background until they answer.
    mode : str
        ``"peer"``, ``"client"`` or ``"router"``.
    config_file : str, optional
        A zenoh JSON5 file for routers and other hosts; ``listen``/``connect`` then add to it.
    lease_ms : int, optional
        Lease [ms] of this session's links: how long a frozen process takes to be declared
        gone by the others (zenoh's default is 10 000). Vehicles and bridges set 1000.
    role : str, optional
        ``"station"``, ``"vehicle"`` or ``"router"``: authenticate as this role (and, when
        listening, deny other sessions everything but their role's keys). Every quadgs
        component passes one; None is a bare session (tests, other tools).
    trust : Trust, optional
        The credentials; default :func:`~quadgs.protocol.links.zenoh_trust.load_trust`.

    Returns
    -------
    zenoh.Config
    """
    if mode not in MODES:
        raise LinkError(f"zenoh mode {mode!r} is not one of {', '.join(MODES)}")
    listen_eps = _endpoints(listen, "listen")
    connect_eps = _endpoints(connect, "connect")
    if config_file is not None:
        try:
            config = zenoh.Config.from_file(config_file)
        except Exception as error:  # zenoh raises its own ZError for a bad file
            raise LinkError(f"zenoh configuration {config_file}: {error}") from None
    else:
        config = zenoh.Config()
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("scouting/gossip/enabled", "false")
        config.insert_json5("listen/endpoints", json.dumps(listen_eps))
    config.insert_json5("mode", json.dumps(mode))
    if config_file is not None and listen_eps:
        config.insert_json5("listen/endpoints", json.dumps(listen_eps))
    if lease_ms is not None:
        config.insert_json5("transport/link/tx/lease", json.dumps(int(lease_ms)))
    if connect_eps:
        config.insert_json5("connect/endpoints", json.dumps(connect_eps))
        config.insert_json5("connect/timeout_ms", json.dumps({mode: -1}))
        config.insert_json5("connect/exit_on_failure", json.dumps({mode: False}))
        config.insert_json5("connect/retry", json.dumps(_RETRY_PERIOD_MS))
        config.insert_json5("scouting/delay", "0")
    if role is not None:
        _apply_role(config, role, trust, listen_eps, connect_eps, mode)
    return config


def _apply_role(
    config: zenoh.Config,
    role: str,
    trust: Trust | None,
    listen_eps: list[str],
    connect_eps: list[str],
    mode: str,
) -> None:
    if not listen_eps:  # a configuration file may listen by itself
        configured = json.loads(config.get_json("listen/endpoints"))
        listen_eps = configured.get(mode, []) if isinstance(configured, dict) else configured
    _check_stays_local([*listen_eps, *connect_eps])
    trust = load_trust() if trust is None else trust
    listening = bool(listen_eps) or mode == "router"
    config.insert_json5("transport/auth/usrpwd", json.dumps(usrpwd(trust, role, listening)))
    if listening:
        config.insert_json5("access_control", json.dumps(access_control(role)))
    if _uses_tls([*listen_eps, *connect_eps]):
        for key, value in tls_settings(trust.users_file.parent, role).items():
            config.insert_json5(f"transport/link/tls/{key}", json.dumps(value))


def client_config_text(
    role: str, connect: str | Sequence[str] = DEFAULT_ENDPOINT, trust: Trust | None = None
) -> str:
    """A zenoh JSON5 client configuration with ``role``'s credentials, for any zenoh client.

    ``zenoh.Config.from_file`` (or ``zenohd -c``, or the C and Rust bindings) opens it as it is;
    the session it opens may do what ``role`` may do on a quadgs vehicle or router.

    Parameters
    ----------
    role : str
        ``"station"`` or ``"vehicle"``.
    connect : str or sequence of str
        The endpoints to connect to (a vehicle's or a router's).
    trust : Trust, optional
        The credentials; default :func:`~quadgs.protocol.links.zenoh_trust.load_trust`.
    """
    if role not in ("station", "vehicle"):
        raise LinkError(f"zenoh-config role {role!r} is not station or vehicle")
    endpoints = _endpoints(connect, "connect")
    _check_stays_local(endpoints)
    trust = load_trust() if trust is None else trust
    transport: dict[str, object] = {"auth": {"usrpwd": usrpwd(trust, role, listening=False)}}
    if _uses_tls(endpoints):
        transport["link"] = {"tls": tls_settings(trust.users_file.parent, role)}
    config = {
        "mode": "client",
        "connect": {"endpoints": endpoints},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": transport,
    }
    header = (
        f"// zenoh client configuration for a quadgs {role} (made by quadgs zenoh-config from\n"
        f"// {trust.users_file}). It holds a password: keep it private (chmod 600).\n"
    )
    return header + json.dumps(config, indent=2) + "\n"
