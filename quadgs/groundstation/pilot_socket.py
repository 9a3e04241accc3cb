"""The page's second websocket: the pilot script's gamepad, on-screen stick and held keys.

viser's control panel throttles input to one message per 50 ms and has no hook for page
JavaScript (``shared/notes/viser.md``), so the pilot script (``assets/pilot.js``) talks to
this server of ours instead. It binds the dashboard's own address (127.0.0.1 unless asked)
on a free port and authenticates every connection twice:

- a token per browser tab, handed to that tab only inside its own ``add_html`` content, names
  the tab (so the arbiter decides whether its sticks fly) and cannot be guessed;
- ``Origin`` must be ``http://`` on the dashboard's port (a foreign page cannot connect).

Messages are decoded by :mod:`~quadgs.groundstation.gamepad`; what they do is the caller's
``on_request(tab_id, request, step_s)``, run on the connection's thread. A connection that
closes while its pad was flying counts as the pad lost. The other way, :meth:`send_to` gives a
tab's script what its instruments draw.
"""

from __future__ import annotations

import contextlib
import http
import json
import logging
import secrets
import threading
import time
from collections.abc import Callable
from urllib.parse import parse_qs, urlsplit

from websockets.exceptions import ConnectionClosed
from websockets.sync.server import Server, ServerConnection, serve

from quadgs.groundstation.gamepad import Lost, PilotMessageError, PilotRequest, StickInput, parse

log = logging.getLogger(__name__)

#: The path the pilot script connects to.
PATH = "/quadgs-pilot"
#: Messages larger than this are refused [bytes] (a sticks message is about 120).
MAX_MESSAGE_BYTES = 4096

OnRequest = Callable[[int, PilotRequest, float], None]


class PilotSocket:
    """The pilot script's websocket server, one thread, tokens per tab.

    Parameters
    ----------
    host : str
        Address to bind (the dashboard's).
    page_port : int
        The dashboard's port: the only ``Origin`` port accepted.
    on_request : callable
        ``on_request(tab_id, request, step_s)`` with ``step_s`` [s] since that tab's previous
        sticks message (0 for the first).
    """

    def __init__(self, host: str, page_port: int, on_request: OnRequest) -> None:
        self._page_port = page_port
        self._on_request = on_request
        self._tokens: dict[str, int] = {}
        self._connections: dict[int, set[ServerConnection]] = {}
        self._lock = threading.Lock()
        self._server: Server = serve(
            self._handle,
            host,
            0,
            process_request=self._check,
            max_size=MAX_MESSAGE_BYTES,
            compression=None,
        )
        self.port: int = self._server.socket.getsockname()[1]
        self._thread = threading.Thread(
            target=self._server.serve_forever, name="quadgs-pilot-socket", daemon=True
        )
        self._thread.start()

    def register(self, tab_id: int) -> str:
        """A new token for tab ``tab_id`` (to be put in that tab's page only)."""
        token = secrets.token_urlsafe(24)
        with self._lock:
            self._tokens[token] = tab_id
        return token

    def forget(self, tab_id: int) -> None:
        """The tab closed: its tokens no longer open a connection."""
        with self._lock:
            for token in [t for t, tab in self._tokens.items() if tab == tab_id]:
                del self._tokens[token]
            self._connections.pop(tab_id, None)

    def send_to(self, tab_id: int, message: dict) -> None:
        """Send ``message`` (JSON) to every open connection of tab ``tab_id``."""
        with self._lock:
            connections = list(self._connections.get(tab_id, ()))
        if not connections:
            return
        text = json.dumps(message)
        for connection in connections:
            with contextlib.suppress(ConnectionClosed):  # closing: its handler says so
                connection.send(text)

    def _tab(self, path: str) -> int | None:
        parts = urlsplit(path)
        token = parse_qs(parts.query).get("token", [""])[0]
        if parts.path != PATH:
            return None
        with self._lock:
            return self._tokens.get(token)

    def _check(self, connection: ServerConnection, request):
        origin = request.headers.get("Origin", "")
        parts = urlsplit(origin)
        if parts.scheme != "http" or parts.port != self._page_port:
            return connection.respond(http.HTTPStatus.FORBIDDEN, "origin not accepted\n")
        if self._tab(request.path) is None:
            return connection.respond(http.HTTPStatus.FORBIDDEN, "token not accepted\n")
        return None

    def _handle(self, connection: ServerConnection) -> None:
        tab_id = self._tab(connection.request.path)
        if tab_id is None:  # forgotten between the handshake and now
            connection.close()
            return
        last_sticks_s: float | None = None
        flying = False
        with self._lock:
            self._connections.setdefault(tab_id, set()).add(connection)
        try:
            for raw in connection:
                try:
                    request = parse(json.loads(raw))
                except (ValueError, PilotMessageError) as error:
                    log.warning("pilot socket: tab %s sent a bad message: %s", tab_id, error)
                    continue
                step_s = 0.0
                if isinstance(request, StickInput):
                    now = time.monotonic()
                    step_s = 0.0 if last_sticks_s is None else now - last_sticks_s
                    last_sticks_s = now
                    flying = True
                elif isinstance(request, Lost):
                    flying = False
                    last_sticks_s = None
                self._on_request(tab_id, request, step_s)
        except ConnectionClosed:
            pass
        finally:
            with self._lock:
                self._connections.get(tab_id, set()).discard(connection)
        if flying:
            self._on_request(tab_id, Lost("the page's pilot connection closed"), 0.0)

    def close(self) -> None:
        """Stop serving; open connections are closed."""
        self._server.shutdown()
        self._thread.join(timeout=2.0)
