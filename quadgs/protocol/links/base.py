"""The one interface every link has: open, send bytes, receive bytes, state, statistics.

A link carries bytes and nothing else changes them. For its statistics it also runs the
telemetry parser over what it receives (so it can count lines, rejected lines by reason, and
the time since the last good data line); a station may take those parsed lines through
:meth:`Link.set_telemetry_receiver` instead of parsing a second time.

Callbacks run on the link's own thread. An exception in one is logged and counted, never
allowed to stop the link.
"""

from __future__ import annotations

import logging
import threading
import time
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

from quadgs.protocol.budget import BITS_PER_BYTE
from quadgs.protocol.control_gate import ClaimReply
from quadgs.protocol.downlink import BasicTelemetry, FullTelemetry, Parsed, TelemetryDecoder
from quadgs.protocol.uplink import START_BYTE

log = logging.getLogger(__name__)

RATE_WINDOW_S = 1.0


class LinkState(Enum):
    """CONNECTING: opened, the vehicle not seen yet; UP: carrying bytes; DOWN: lost, retrying."""

    CONNECTING = "connecting"
    UP = "up"
    DOWN = "down"


@dataclass(frozen=True)
class LinkStats:
    """A snapshot of a link's counters.

    Attributes
    ----------
    state : LinkState
    bytes_tx, bytes_rx : int
        Bytes sent and received [B].
    packets_tx : int
        Uplink packets sent (start bytes among the bytes sent).
    lines_rx : int
        Downlink lines received, every kind.
    unsent_bytes : int
        Bytes :meth:`Link.send` could not deliver (link down, device error, no subscriber).
    rejected : dict of str to int
        Rejected downlink lines per reason (``protocol.downlink.REJECT_REASONS``).
    accepted : dict of str to int
        Downlink lines taken, per kind (basic, full, header, status).
    downs : int
        Times the link went from UP to DOWN.
    callback_errors : int
        Exceptions raised by receiver callbacks (logged, then ignored).
    baud : int or None
        Serial rate [bit/s]; None for links without one.
    tx_bytes_per_s, rx_bytes_per_s : float
        Over the last second [B/s].
    tx_use, rx_use : float or None
        Fraction of the baud rate in use each way (8N1), None without a baud rate.
    since_rx_s, since_data_line_s : float or None
        Time since the last byte, and since the last good data line [s]; None if never.
    """

    state: LinkState
    bytes_tx: int
    bytes_rx: int
    packets_tx: int
    lines_rx: int
    unsent_bytes: int
    rejected: dict[str, int]
    accepted: dict[str, int]
    downs: int
    callback_errors: int
    baud: int | None
    tx_bytes_per_s: float
    rx_bytes_per_s: float
    tx_use: float | None
    rx_use: float | None
    since_rx_s: float | None
    since_data_line_s: float | None


class _RateMeter:
    """Bytes per second over the last :data:`RATE_WINDOW_S` (monotonic clock)."""

    def __init__(self) -> None:
        self._events: deque[tuple[float, int]] = deque()
        self._total = 0

    def add(self, now: float, n: int) -> None:
        self._events.append((now, n))
        self._total += n
        self._trim(now)

    def _trim(self, now: float) -> None:
        while self._events and now - self._events[0][0] > RATE_WINDOW_S:
            self._total -= self._events.popleft()[1]

    def rate(self, now: float) -> float:
        self._trim(now)
        return self._total / RATE_WINDOW_S


class Link(ABC):
    """A byte link to one vehicle. Use as a context manager, or call open() and close()."""

    def __init__(self, baud: int | None = None) -> None:
        self.baud = baud
        self._lock = threading.Lock()
        self._state_changed = threading.Condition()
        self._state = LinkState.CONNECTING
        self._receiver: Callable[[bytes], None] | None = None
        self._telemetry_receiver: Callable[[Parsed], None] | None = None
        self._state_listener: Callable[[LinkState], None] | None = None
        self._decoder = TelemetryDecoder()
        self._bytes_tx = self._bytes_rx = self._packets_tx = self._unsent = 0
        self._downs = self._callback_errors = 0
        self._tx_rate = _RateMeter()
        self._rx_rate = _RateMeter()
        self._last_rx: float | None = None
        self._last_data_line: float | None = None

    # the interface -------------------------------------------------------------------
    @abstractmethod
    def open(self) -> None:
        """Start the link (its threads); returns at once, the state says when it is up."""

    @abstractmethod
    def close(self) -> None:
        """Stop the link and join every thread it started; safe to call twice."""

    def send(self, data: bytes) -> None:
        """Send bytes to the vehicle; never raises, counts what it could not send."""
        data = bytes(data)
        if not data:
            return
        try:
            sent = self._write(data)
        except Exception:  # a link's send must not take the caller down with it
            log.exception("%s: send failed", self)
            sent = False
        now = time.monotonic()
        with self._lock:
            if sent:
                self._bytes_tx += len(data)
                self._packets_tx += data.count(START_BYTE)
                self._tx_rate.add(now, len(data))
            else:
                self._unsent += len(data)

    @abstractmethod
    def _write(self, data: bytes) -> bool:
        """Put ``data`` on the wire; False if it could not."""

    def set_receiver(self, callback: Callable[[bytes], None] | None) -> None:
        """``callback(data)`` for every chunk received, on the link's thread."""
        self._receiver = callback

    def set_telemetry_receiver(self, callback: Callable[[Parsed], None] | None) -> None:
        """``callback(line)`` for every downlink line parsed (``protocol.downlink`` types)."""
        self._telemetry_receiver = callback

    def set_state_listener(self, callback: Callable[[LinkState], None] | None) -> None:
        """``callback(state)`` on every change of state, on the link's thread."""
        self._state_listener = callback

    @property
    def state(self) -> LinkState:
        """CONNECTING, UP or DOWN."""
        return self._state

    def wait_for_state(self, state: LinkState, timeout_s: float) -> bool:
        """Block until the link is in ``state`` or ``timeout_s`` [s] passes; True if reached."""
        deadline = time.monotonic() + timeout_s
        with self._state_changed:
            while self._state is not state:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._state_changed.wait(left)
        return True

    # who controls the vehicle: a point-to-point link (serial) is its one station's alone;
    # a shared one (zenoh) overrides these (protocol.links.zenoh_control)
    station: str | None = None
    #: Whether the vehicle at the other end names its one controlling station.
    arbitrated = False

    def claim(self, take: bool = False, timeout_s: float = 1.0) -> ClaimReply | None:
        """Ask the vehicle for control; None where nothing arbitrates (nobody else can fly)."""
        return None

    def release_claim(self) -> None:
        """Let go of the vehicle (nothing to do where nothing arbitrates)."""
        return None

    @property
    def control_holder(self) -> str | None:
        """The station the vehicle names as its holder (None where nothing arbitrates)."""
        return None

    def set_control_listener(self, callback: Callable[[str | None], None] | None) -> None:
        """``callback(holder)`` whenever the vehicle names a holder (never, here)."""
        return None

    def stats(self) -> LinkStats:
        """A snapshot of the counters."""
        now = time.monotonic()
        with self._lock:
            tx_rate = self._tx_rate.rate(now)
            rx_rate = self._rx_rate.rate(now)
            parser = self._decoder.parser
            return LinkStats(
                state=self._state,
                bytes_tx=self._bytes_tx,
                bytes_rx=self._bytes_rx,
                packets_tx=self._packets_tx,
                lines_rx=self._decoder.splitter.lines,
                unsent_bytes=self._unsent,
                rejected=dict(parser.rejected),
                accepted=dict(parser.accepted),
                downs=self._downs,
                callback_errors=self._callback_errors,
                baud=self.baud,
                tx_bytes_per_s=tx_rate,
                rx_bytes_per_s=rx_rate,
                tx_use=None if not self.baud else tx_rate * BITS_PER_BYTE / self.baud,
                rx_use=None if not self.baud else rx_rate * BITS_PER_BYTE / self.baud,
                since_rx_s=None if self._last_rx is None else now - self._last_rx,
                since_data_line_s=(
                    None if self._last_data_line is None else now - self._last_data_line
                ),
            )

    def __enter__(self) -> Link:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # for subclasses ---------------------------------------------------------------
    def _set_state(self, state: LinkState) -> None:
        with self._state_changed:
            if state is self._state:
                return
            if self._state is LinkState.UP and state is LinkState.DOWN:
                self._downs += 1
            self._state = state
            self._state_changed.notify_all()
        self._call(self._state_listener, state)

    def _received(self, data: bytes) -> None:
        now = time.monotonic()
        with self._lock:
            self._bytes_rx += len(data)
            self._rx_rate.add(now, len(data))
            self._last_rx = now
            lines = self._decoder.feed(data)
            if any(isinstance(x, BasicTelemetry | FullTelemetry) for x in lines):
                self._last_data_line = now
        self._call(self._receiver, data)
        for line in lines:
            self._call(self._telemetry_receiver, line)

    def _call(self, callback: Callable | None, arg: object) -> None:
        if callback is None:
            return
        try:
            callback(arg)
        except Exception:  # a broken callback must not stop the link's thread
            with self._lock:
                self._callback_errors += 1
            log.exception("%s: callback %r failed", self, callback)
