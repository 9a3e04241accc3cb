"""Zenoh key expressions of PROTOCOL.md and a safe session configuration.

``zenoh_config`` never lets a session listen on every interface (zenoh's default): it
listens only where asked, turns multicast and gossip scouting off, and connects only to the
endpoints given, retrying in the background so a station may start before its vehicle.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence

import zenoh

from quadgs.protocol.errors import LinkError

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


def zenoh_config(
    listen: str | Sequence[str] | None = None,
    connect: str | Sequence[str] | None = None,
    mode: str = "peer",
    config_file: str | None = None,
    lease_ms: int | None = None,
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
    return config
