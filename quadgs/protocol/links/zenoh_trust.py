"""Who may talk on the zenoh link: credentials per role and the access control of listeners.

Every quadgs session authenticates with zenoh's user/password scheme (``transport/auth/usrpwd``)
as one of three roles:

- ``station``: may publish uplinks, subscribe to downlinks, truth and liveliness, query info,
  claim a vehicle (its ``controller/<station>`` token, ``control`` queries) and hear who holds
  it (``controller``);
- ``vehicle`` (simulated vehicles and serial bridges): may publish its downlink, truth and
  holder, hold its liveliness token, answer its info and control queryables and watch the
  claim tokens;
- ``router``: carries both directions between the others.

The credentials are generated on first use into one file, ``zenoh-users`` (``user:password``
lines, which is also the dictionary a listening session checks others against), mode 0600 in
a 0700 directory: ``$XDG_CONFIG_HOME/quadgs`` or ``~/.config/quadgs``. A file that others can
read is refused. Copy that directory to another host (by a channel you trust) to let its
sessions in.

zenoh authenticates the session that *connects* to the one that *listens*; the listener learns
the remote's user name and its access control (:func:`access_control`) gives each remote role
only its keys, everything else is denied. The connecting side learns nothing about the listener
from usrpwd alone: across hosts, TLS (``tls/`` endpoints, certificates under the same directory,
see :mod:`quadgs.protocol.links.zenoh_tls`) proves the listener is one of ours and encrypts.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from quadgs.protocol.errors import LinkError
from quadgs.protocol.links.zenoh_tls import ROUTER_CN

ROLES = ("station", "vehicle", "router")
#: The zenoh user name of each role.
USERS = MappingProxyType({role: f"quadgs-{role}" for role in ROLES})
USERS_FILE = "zenoh-users"
#: What a listener of each role lets each remote role do (listeners only: see the module doc).
REMOTE_ROLES = MappingProxyType(
    {"vehicle": ("station", "router"), "router": ("station", "vehicle", "router")}
)
_PASSWORD_BYTES = 24


def config_dir() -> Path:
    """``$XDG_CONFIG_HOME/quadgs``, or ``~/.config/quadgs`` when the variable is unset."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "quadgs"


@dataclass(frozen=True)
class Trust:
    """The credentials of every role, read from (or first written to) ``users_file``."""

    users_file: Path
    passwords: Mapping[str, str]

    def user(self, role: str) -> str:
        """The zenoh user name of ``role``."""
        return USERS[_check_role(role)]

    def password(self, role: str) -> str:
        """The password of ``role``."""
        return self.passwords[self.user(role)]


def _check_role(role: str) -> str:
    if role not in ROLES:
        raise LinkError(f"zenoh role {role!r} is not one of {', '.join(ROLES)}")
    return role


def _new_users_text() -> str:
    return "".join(f"{user}:{secrets.token_hex(_PASSWORD_BYTES)}\n" for user in USERS.values())


def _create(path: Path) -> None:
    """Write fresh credentials to ``path`` unless another process got there first."""
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}")
    descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(descriptor, "w") as file:
            file.write(_new_users_text())
        with contextlib.suppress(FileExistsError):  # two first uses keep one set
            os.link(temporary, path)
    finally:
        temporary.unlink()


def _read(path: Path) -> dict[str, str]:
    mode = stat.S_IMODE(path.stat().st_mode)
    if mode & 0o077:
        raise LinkError(
            f"zenoh credentials {path} can be read by others (mode {mode:04o}): chmod 600 {path}"
        )
    passwords: dict[str, str] = {}
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        user, sep, password = line.partition(":")
        if not sep or not user or not password:
            raise LinkError(f"zenoh credentials {path} line {number}: expected user:password")
        passwords[user] = password
    missing = [user for user in USERS.values() if user not in passwords]
    if missing:
        raise LinkError(
            f"zenoh credentials {path} lack {', '.join(missing)} "
            "(remove the file to generate a new set, then copy it to every host)"
        )
    return passwords


def load_trust(directory: Path | None = None) -> Trust:
    """The credentials under ``directory`` (default :func:`config_dir`), made on first use.

    Raises
    ------
    LinkError
        If the file is readable by group or others, or malformed.
    """
    path = (config_dir() if directory is None else Path(directory)) / USERS_FILE
    if not path.exists():
        _create(path)
    return Trust(users_file=path, passwords=MappingProxyType(_read(path)))


def usrpwd(trust: Trust, role: str, listening: bool) -> dict[str, str]:
    """The ``transport/auth/usrpwd`` block of a session of ``role``.

    A listening session also gets the dictionary it checks connecting sessions against.
    """
    block = {"user": trust.user(role), "password": trust.password(role)}
    if listening:
        block["dictionary_file"] = str(trust.users_file)
    return block


def _rule(rule_id: str, flow: str, messages: list[str], leaves: list[str]) -> dict[str, object]:
    return {
        "id": rule_id,
        "messages": messages,
        "flows": [flow],
        "permission": "allow",
        "key_exprs": [f"quad/*/{leaf}" for leaf in leaves],
    }


# What a remote station may send in (ingress) and be sent (egress); a vehicle's is the mirror.
_STATION_RULES = [
    _rule("station-uplink-in", "ingress", ["put"], ["uplink"]),
    _rule("station-asks-in", "ingress", ["declare_subscriber"], ["downlink", "truth"]),
    _rule(
        "station-asks-alive-in",
        "ingress",
        ["declare_liveliness_subscriber", "liveliness_query"],
        ["alive"],
    ),
    _rule("station-query-in", "ingress", ["query"], ["info"]),
    _rule("station-telemetry-out", "egress", ["put"], ["downlink", "truth"]),
    _rule("station-alive-out", "egress", ["liveliness_token"], ["alive"]),
    _rule("station-info-out", "egress", ["reply", "declare_queryable"], ["info"]),
    _rule("station-listens-out", "egress", ["declare_subscriber"], ["uplink"]),
    # One controller per vehicle (docs/fleet.md): the station's claim token, its requests and
    # the vehicle's announcements of who holds it.
    _rule("station-claim-in", "ingress", ["liveliness_token"], ["controller/*"]),
    _rule("station-control-in", "ingress", ["query"], ["control"]),
    _rule("station-holder-in", "ingress", ["declare_subscriber"], ["controller"]),
    _rule("station-control-out", "egress", ["reply", "declare_queryable"], ["control"]),
    _rule("station-holder-out", "egress", ["put"], ["controller"]),
    _rule(
        "station-claims-watched-out",
        "egress",
        ["declare_liveliness_subscriber", "liveliness_query"],
        ["controller/*"],
    ),
]
_VEHICLE_RULES = [
    _rule("vehicle-telemetry-in", "ingress", ["put"], ["downlink", "truth"]),
    _rule("vehicle-alive-in", "ingress", ["liveliness_token"], ["alive"]),
    _rule("vehicle-info-in", "ingress", ["reply", "declare_queryable"], ["info"]),
    _rule("vehicle-listens-in", "ingress", ["declare_subscriber"], ["uplink"]),
    _rule("vehicle-uplink-out", "egress", ["put"], ["uplink"]),
    _rule("vehicle-asks-out", "egress", ["declare_subscriber"], ["downlink", "truth"]),
    _rule(
        "vehicle-asks-alive-out",
        "egress",
        ["declare_liveliness_subscriber", "liveliness_query"],
        ["alive"],
    ),
    _rule("vehicle-query-out", "egress", ["query"], ["info"]),
    _rule("vehicle-holder-in", "ingress", ["put"], ["controller"]),
    _rule("vehicle-control-in", "ingress", ["reply", "declare_queryable"], ["control"]),
    _rule(
        "vehicle-claims-watched-in",
        "ingress",
        ["declare_liveliness_subscriber", "liveliness_query"],
        ["controller/*"],
    ),
    _rule("vehicle-claim-out", "egress", ["liveliness_token"], ["controller/*"]),
    _rule("vehicle-control-out", "egress", ["query"], ["control"]),
    _rule("vehicle-holder-out", "egress", ["declare_subscriber"], ["controller"]),
]
_RULES_OF = {"station": _STATION_RULES, "vehicle": _VEHICLE_RULES}


def access_control(local_role: str) -> dict[str, object]:
    """The ``access_control`` block of a listening session of ``local_role``.

    Denies by default; each remote role (by its zenoh user name) gets only its keys. A router
    carries what stations and vehicles may send, so a remote router gets both sets.
    """
    if local_role not in REMOTE_ROLES:
        raise LinkError(f"a {local_role} session does not listen for others")
    rules: dict[str, dict[str, object]] = {}
    policies = []
    for remote in REMOTE_ROLES[local_role]:
        granted = _RULES_OF.get(remote) or (_STATION_RULES + _VEHICLE_RULES)
        for rule in granted:
            rules[str(rule["id"])] = rule
        policies.append(
            {"id": f"{remote}s", "rules": [str(r["id"]) for r in granted], "subjects": [remote]}
        )
    subjects = [{"id": remote, "usernames": [USERS[remote]]} for remote in REMOTE_ROLES[local_role]]
    if "router" in REMOTE_ROLES[local_role]:
        # The router this one connected to: zenoh's usrpwd names only those that connect in.
        subjects.append({"id": "router-tls", "cert_common_names": [ROUTER_CN]})
        router_rules = [str(r["id"]) for r in _STATION_RULES + _VEHICLE_RULES]
        policies.append({"id": "routers-tls", "rules": router_rules, "subjects": ["router-tls"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": list(rules.values()),
        "subjects": subjects,
        "policies": policies,
    }
