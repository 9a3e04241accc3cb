"""Only the dashboard's own page, at the address it serves, may load it or open its websocket.

A web page the operator happens to open elsewhere can make the browser connect to
``ws://127.0.0.1:8080`` (a cross-site websocket: the browser sends that page's ``Origin``)
or can point a name it controls at this machine (DNS rebinding: the browser sends that
name as ``Host``). Either would let a foreign page fly the vehicle. So every HTTP request
and websocket handshake is checked before viser sees it:

- ``Host`` must name the address served: on loopback ``127.0.0.1`` or ``localhost`` (or
  ``[::1]``) with the port; bound beyond loopback, an IP address, ``localhost`` or this
  machine's own name. A rebinding attacker's name is none of these.
- ``Origin``, when the client sends one (a browser always does on a websocket), must be
  ``http://`` and an accepted ``Host``.
- Bound beyond loopback, a token is required as well (as Jupyter does): the URL printed at
  start carries ``?token=...``; the first request with it gets a cookie (HttpOnly,
  SameSite=Strict) that the page's later requests and its websocket carry.

viser has no hook for this. Its websocket server is a ``websockets`` ``Server`` whose
``process_request`` runs for every HTTP request and handshake; :func:`protect` finds that
server by its listening port and wraps its ``process_request`` with :func:`judge` (a pure
function). If viser stops using ``websockets`` that way, :func:`protect` raises rather
than serving an unguarded page (``tests/test_gs_web_guard.py`` checks it against the
installed viser).

A bare TCP probe of the port, or a connection closed before its request, makes
``websockets`` log a chained traceback; :class:`OneLineHandshakeErrors` turns that into one
line.
"""

from __future__ import annotations

import gc
import hmac
import http
import inspect
import ipaddress
import logging
import secrets
import socket
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from http.cookies import SimpleCookie
from urllib.parse import parse_qs, urlsplit

from quadgs.errors import QuadgsError

log = logging.getLogger(__name__)

#: The query parameter and (with the port appended) the cookie that carry the token.
TOKEN_PARAM = "token"
COOKIE_PREFIX = "quadgs_token_"
_LOOPBACK_NAMES = ("localhost", "127.0.0.1", "[::1]")


class GuardError(QuadgsError, RuntimeError):
    """The page could not be guarded (viser's server is not where it is looked for)."""


def is_loopback(host: str) -> bool:
    """True if ``host`` (an address to bind) only accepts connections from this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class Policy:
    """What the page accepts.

    Attributes
    ----------
    port : int
        The port served.
    loopback : bool
        Bound to a loopback address only.
    names : frozenset of str
        Host names accepted in ``Host`` (lower case, without the port); bound beyond
        loopback, IP address literals are accepted too.
    token : str or None
        Required beyond loopback; ``None`` on loopback.
    """

    port: int
    loopback: bool
    names: frozenset[str]
    token: str | None

    @property
    def cookie_name(self) -> str:
        """The token's cookie (per port: two dashboards on one machine do not mix)."""
        return f"{COOKIE_PREFIX}{self.port}"


def policy_for(host: str, port: int, token: str | None = None) -> Policy:
    """The policy for a page served on ``host:port`` (a new token beyond loopback)."""
    if is_loopback(host):
        names = {*_LOOPBACK_NAMES, host.lower()}
        return Policy(port, True, frozenset(names), None)
    names = {"localhost", host.lower()}
    for name in (socket.gethostname(), socket.getfqdn()):
        names |= {name.lower(), f"{name.lower()}.local"}
    return Policy(port, False, frozenset(names), token or secrets.token_urlsafe(24))


@dataclass(frozen=True)
class Verdict:
    """What to do with one request: pass it on, or refuse it with a status and a reason."""

    ok: bool
    reason: str = ""
    status: int = http.HTTPStatus.FORBIDDEN
    set_cookie: str | None = None


def _host_ok(policy: Policy, value: str) -> bool:
    """``value`` is ``name[:port]`` as in a Host header or after ``http://`` in an Origin."""
    value = value.strip().lower()
    if value.startswith("["):
        name, _, rest = value.partition("]")
        name += "]"
        port_text = rest[1:] if rest.startswith(":") else ""
    else:
        name, _, port_text = value.partition(":")
    port = int(port_text) if port_text.isdigit() else (80 if not port_text else -1)
    if port != policy.port:
        return False
    if name in policy.names:
        return True
    if policy.loopback:
        return False
    try:
        ipaddress.ip_address(name.strip("[]"))
    except ValueError:
        return False
    return True  # an address literal cannot be rebound to another machine


def judge(policy: Policy, path: str, headers: Mapping[str, str]) -> Verdict:
    """Accept or refuse one HTTP request or websocket handshake.

    Parameters
    ----------
    policy : Policy
        What is accepted.
    path : str
        The request target, with its query (``/?token=...``).
    headers : mapping of str to str
        The request's headers (case-insensitive lookup, as ``websockets`` gives them).

    Returns
    -------
    Verdict
    """
    host = headers.get("Host")
    if host is None or not _host_ok(policy, host):
        return Verdict(False, f"Host {host!r} is not this dashboard's address")
    origin = headers.get("Origin")
    if origin is not None:
        scheme, _, rest = origin.partition("://")
        if scheme.lower() != "http" or not _host_ok(policy, rest):
            return Verdict(False, f"Origin {origin!r} is not this dashboard's page")
    if policy.token is None:
        return Verdict(True)
    given = parse_qs(urlsplit(path).query).get(TOKEN_PARAM, [""])[0]
    if given:
        if hmac.compare_digest(given, policy.token):
            cookie = f"{policy.cookie_name}={policy.token}; Path=/; HttpOnly; SameSite=Strict"
            return Verdict(True, set_cookie=cookie)
        return Verdict(False, "wrong token", http.HTTPStatus.UNAUTHORIZED)
    jar = SimpleCookie()
    try:
        jar.load(headers.get("Cookie", ""))
    except Exception:  # a malformed Cookie header is simply no token
        jar = SimpleCookie()
    morsel = jar.get(policy.cookie_name)
    if morsel is not None and hmac.compare_digest(morsel.value, policy.token):
        return Verdict(True)
    return Verdict(
        False,
        "this dashboard needs the token of the URL it printed (?token=...)",
        http.HTTPStatus.UNAUTHORIZED,
    )


class OneLineHandshakeErrors(logging.Filter):
    """``websockets``' "opening handshake failed" and its traceback, as one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        """Rewrite the record in place; never drops it."""
        if record.getMessage() == "opening handshake failed":
            cause = record.exc_info[1] if record.exc_info else None
            while cause is not None and cause.__cause__ is not None:
                cause = cause.__cause__
            what = f" ({cause})" if cause is not None else ""
            record.msg = f"quadgs web: a connection closed without a valid request{what}"
            record.args = ()
            record.exc_info = None
            record.exc_text = None
            record.levelno, record.levelname = logging.WARNING, "WARNING"
        return True


def _websockets_server(port: int):
    """The ``websockets.asyncio.server.Server`` listening on ``port`` in this process."""
    from websockets.asyncio.server import Server

    for candidate in gc.get_objects():
        try:
            is_server = isinstance(candidate, Server)
        except ReferenceError:  # a weak proxy whose object is gone (seen with other servers)
            continue
        if is_server:
            try:
                ports = {s.getsockname()[1] for s in candidate.sockets}
            except (OSError, RuntimeError):
                continue
            if port in ports:
                return candidate
    return None


@dataclass(frozen=True)
class Guard:
    """A protected page: its policy and the address to give the user."""

    policy: Policy
    host: str

    @property
    def url(self) -> str:
        """The page's address, with the token when one is needed."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        base = f"http://{host}:{self.policy.port}"
        if self.policy.token is None:
            return base
        return f"{base}/?{TOKEN_PARAM}={self.policy.token}"


def protect(server, host: str, port: int, token: str | None = None) -> Guard:
    """Guard a started ``viser.ViserServer`` on ``host:port``.

    Raises
    ------
    GuardError
        viser's websocket server could not be found: the page would be unguarded.
    """
    handshake_log = logging.getLogger("websockets.server")
    if not any(isinstance(f, OneLineHandshakeErrors) for f in handshake_log.filters):
        handshake_log.addFilter(OneLineHandshakeErrors())
    target = _websockets_server(server.get_port())
    if target is None:
        raise GuardError(
            "cannot guard the dashboard: viser's websocket server was not found on port "
            f"{port} (has viser changed?); refusing to serve the page unguarded"
        )
    policy = policy_for(host, port, token)
    # Guarding again replaces the guard (a new policy), never stacks one on another.
    inner: Callable | None = getattr(target.process_request, "__wrapped__", target.process_request)

    def guarded(connection, request):
        verdict = judge(policy, request.path, request.headers)
        if not verdict.ok:
            peer = connection.remote_address[0] if connection.remote_address else "?"
            log.warning("web: refused %s from %s: %s", request.path[:40], peer, verdict.reason)
            return connection.respond(verdict.status, f"{verdict.reason}\n")
        response = inner(connection, request) if inner is not None else None
        if inspect.isawaitable(response):
            return _with_cookie_later(response, verdict.set_cookie)
        if response is not None and verdict.set_cookie:
            response.headers["Set-Cookie"] = verdict.set_cookie
        return response

    guarded.__wrapped__ = inner  # type: ignore[attr-defined]
    target.process_request = guarded
    return Guard(policy, host)


async def _with_cookie_later(pending, cookie: str | None):
    response = await pending
    if response is not None and cookie:
        response.headers["Set-Cookie"] = cookie
    return response
