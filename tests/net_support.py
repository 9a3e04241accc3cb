"""A TCP forwarder on loopback whose traffic a test can hold up: a starved or cut-off link.

Zenoh sessions connect through it to a real endpoint; while :meth:`StallingProxy.hold` is
in force no byte crosses either way, so leases run out exactly as on a machine too busy to
send keep-alives, or a radio link gone quiet. Connections made while it holds wait.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager


class StallingProxy:
    """Forward ``127.0.0.1:<port>`` to ``127.0.0.1:<target_port>``; ``endpoint`` for zenoh."""

    def __init__(self, target_port: int) -> None:
        self._target_port = target_port
        self._held = threading.Event()
        self._closed = threading.Event()
        self._sockets: list[socket.socket] = []
        self._server = socket.create_server(("127.0.0.1", 0))
        self.port = self._server.getsockname()[1]
        #: Connections accepted so far (a reconnection after a lost lease adds one).
        self.connections = 0
        threading.Thread(target=self._accept, name="stalling-proxy", daemon=True).start()

    @property
    def endpoint(self) -> str:
        return f"tcp/127.0.0.1:{self.port}"

    @contextmanager
    def hold(self) -> Iterator[None]:
        """Let nothing through inside the ``with`` block."""
        self._held.set()
        try:
            yield
        finally:
            self._held.clear()

    def close(self) -> None:
        self._closed.set()
        for sock in [self._server, *self._sockets]:
            sock.close()  # closing a closed socket is a no-op

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                client, _ = self._server.accept()
                upstream = socket.create_connection(("127.0.0.1", self._target_port))
            except OSError:
                return
            self.connections += 1
            self._sockets += [client, upstream]
            for source, sink in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pump, args=(source, sink), daemon=True).start()

    def _pump(self, source: socket.socket, sink: socket.socket) -> None:
        try:
            while data := source.recv(65536):
                while self._held.is_set() and not self._closed.is_set():
                    time.sleep(0.01)
                sink.sendall(data)
        except OSError:
            pass
        source.close()  # the other side's end: its pump stops at its next recv
        sink.close()
