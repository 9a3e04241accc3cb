"""A real pymavlink ground station for the MAVLink tests and the benchmark."""

from __future__ import annotations

import os
import socket
import threading
import time
from collections import defaultdict

os.environ["MAVLINK20"] = "1"  # before pymavlink picks its dialect

from pymavlink import mavutil


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 nobody is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_for(predicate, timeout_s: float, step_s: float = 0.01) -> bool:
    """Poll ``predicate`` until it holds or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step_s)
    return bool(predicate())


class Gcs:
    """A ground station on ``url`` (``udpin:127.0.0.1:PORT`` as QGroundControl listens).

    A thread receives everything (the newest message of each type in :attr:`last`, every
    COMMAND_ACK and STATUSTEXT in lists); heartbeats go out at 2 Hz while :attr:`beating`.
    """

    def __init__(self, url: str, system_id: int = 255, key: bytes | None = None) -> None:
        self.conn = mavutil.mavlink_connection(url, source_system=system_id, source_component=190)
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True)
        self.system_id = system_id
        self.last: dict[str, object] = {}
        self.seen: dict[str, list[float]] = defaultdict(list)
        self.acks: list = []
        self.texts: list[str] = []
        self.beating = True
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._rx, daemon=True),
            threading.Thread(target=self._beat, daemon=True),
        ]
        self.send(lambda mav: mav.heartbeat_send(6, 8, 0, 0, 4))  # a udpout socket binds
        for thread in self._threads:
            thread.start()

    def _rx(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                msg = self.conn.recv_match(blocking=False)
            if msg is None:
                self.conn.select(0.02)
                continue
            kind = msg.get_type()
            self.last[kind] = msg
            self.seen[kind].append(time.monotonic())
            if kind == "COMMAND_ACK":
                self.acks.append(msg)
            elif kind == "STATUSTEXT":
                # a long text comes in 50-byte chunks sharing an id: join them
                if msg.id and msg.chunk_seq > 0 and self.texts:
                    self.texts[-1] += msg.text
                else:
                    self.texts.append(msg.text)

    def _beat(self) -> None:
        while not self._stop.wait(0.5):
            if self.beating and self.conn.mav is not None:
                self.send(lambda mav: mav.heartbeat_send(6, 8, 0, 0, 4))

    def send(self, action) -> None:
        """``action(mav)`` under the connection's lock (pymavlink is not thread-safe)."""
        with self._lock:
            action(self.conn.mav)

    def arm(self, arm: bool = True, force: bool = False) -> None:
        """COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM to system 1."""
        self.send(
            lambda mav: mav.command_long_send(
                1, 1, 400, 0, 1.0 if arm else 0.0, 21196.0 if force else 0.0, 0, 0, 0, 0, 0
            )
        )

    def manual(self, x: int = 0, y: int = 0, z: int = 500) -> None:
        """MANUAL_CONTROL to system 1."""
        self.send(lambda mav: mav.manual_control_send(1, x, y, z, 0, 0))

    def armed(self) -> bool | None:
        """What the vehicle's last HEARTBEAT said."""
        beat = self.last.get("HEARTBEAT")
        if beat is None:
            return None
        return bool(beat.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def close(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self.conn.close()
