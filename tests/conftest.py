"""Fixtures shared by every test module.

- ``HYPOTHESIS_PROFILE=thorough`` runs property tests with 20x the examples (on demand;
  the default profile keeps the suite fast).
- ``XDG_CONFIG_HOME`` points into each test's own directory (autouse), so the zenoh
  credentials a test makes on first use never touch the real ``~/.config`` and no test sees
  another's; subprocesses inherit it.
- ``zenoh_endpoint``: a free ``tcp/127.0.0.1:PORT`` endpoint string.
- ``zenoh_sessions``: a factory ``open(listen=None, connect=None, mode="peer", role=None)`` of
  real zenoh sessions on loopback (multicast scouting off; ``role`` authenticates), every one
  closed at teardown.
- ``zenoh_peer``: ``(session, endpoint)``, a peer listening on a free loopback endpoint.
- ``zenoh_pair``: a listening and a connected peer, already connected to each other.
- ``pty_device``: a fake serial device: a pseudo-terminal whose slave is reached through a
  stable symlink, so a test can unplug it and plug it back in at the same path.
"""

from __future__ import annotations

import os
import select
import socket
import time
import tty
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh
from hypothesis import HealthCheck, settings

from quadgs.protocol.links.zenoh_keys import zenoh_config

settings.register_profile("default", deadline=None)
settings.register_profile(
    "thorough", max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture(autouse=True)
def private_config_home(tmp_path, monkeypatch) -> Path:
    """``XDG_CONFIG_HOME`` of this test alone: where its zenoh credentials are made."""
    home = tmp_path / "config-home"
    monkeypatch.setenv("XDG_CONFIG_HOME", str(home))
    return home


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def zenoh_endpoint() -> str:
    """A free zenoh endpoint on loopback, e.g. ``tcp/127.0.0.1:40123``."""
    return f"tcp/127.0.0.1:{free_tcp_port()}"


@pytest.fixture
def zenoh_sessions() -> Iterator:
    """Open real zenoh sessions; all are closed at teardown (an open one hangs the exit)."""
    opened: list = []

    def open_session(
        listen: str | None = None,
        connect: str | None = None,
        mode: str = "peer",
        role: str | None = None,
    ):
        session = zenoh.open(zenoh_config(listen=listen, connect=connect, mode=mode, role=role))
        opened.append(session)
        return session

    yield open_session
    for session in reversed(opened):
        session.close()


@pytest.fixture
def zenoh_peer(zenoh_sessions):
    """A peer listening on a free endpoint of its own: ``(session, endpoint)``."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    return zenoh_sessions(listen=endpoint), endpoint


@pytest.fixture
def zenoh_pair(zenoh_sessions, zenoh_endpoint):
    """Two peers on loopback: ``(listener, connector, endpoint)``, connected."""
    listener = zenoh_sessions(listen=zenoh_endpoint)
    connector = zenoh_sessions(connect=zenoh_endpoint)
    return listener, connector, zenoh_endpoint


@dataclass
class PtyDevice:
    """A pseudo-terminal playing a serial device at ``path`` (a symlink to the pty slave).

    The test is the vehicle: it reads and writes ``master_fd``. ``unplug()`` closes the
    master and removes the link (the device is gone); ``plug()`` makes a new pty behind the
    same path.
    """

    path: Path
    master_fd: int = -1

    def plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line editing before the link sets its own mode
        os.symlink(os.ttyname(slave), self.path)
        os.close(slave)
        self.master_fd = master

    def unplug(self) -> None:
        if self.master_fd >= 0:
            os.close(self.master_fd)
            self.master_fd = -1
        if self.path.is_symlink():
            self.path.unlink()

    def write(self, data: bytes) -> None:
        os.write(self.master_fd, data)

    def read_exactly(self, n: int, timeout_s: float = 2.0) -> bytes:
        """``n`` bytes from the link, or fewer if ``timeout_s`` [s] passes first."""

        out = b""
        deadline = time.monotonic() + timeout_s
        while len(out) < n:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.master_fd], [], [], left)[0]:
                break
            out += os.read(self.master_fd, n - len(out))
        return out


@pytest.fixture
def pty_device(tmp_path) -> Iterator[PtyDevice]:
    """A plugged-in :class:`PtyDevice` at ``tmp_path / "ttyQUAD"``, unplugged at teardown."""
    device = PtyDevice(tmp_path / "ttyQUAD")
    device.plug()
    yield device
    device.unplug()


@pytest.fixture(scope="module")
def vehicle(dashboard):
    """The module's dashboard process's vehicle, watched over zenoh (browser tests)."""
    from tests.gs_support import VehicleObserver

    observer = VehicleObserver(dashboard.endpoint)
    yield observer
    observer.close()


@pytest.fixture(scope="module")
def browser():
    """One headless Debian chromium for the module (browser tests)."""
    playwright_api = pytest.importorskip("playwright.sync_api")
    from tests.gs_support import launch_chromium

    with playwright_api.sync_playwright() as p:
        chromium = launch_chromium(p)
        yield chromium
        chromium.close()
