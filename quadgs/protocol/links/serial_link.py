"""A serial link (XBee or USB cable) over pyserial, which survives the device going away.

One reader thread owns the port: it opens the device, reads, and when reading fails (a pty
whose other end closed, a USB adapter pulled out) it closes the port, reports DOWN and tries
to open the same path again every ``reconnect_interval_s``, so plugging the adapter back in
(udev gives it the same /dev/serial/by-id name) brings the link UP by itself.
"""

from __future__ import annotations

import contextlib
import logging
import threading

import serial

from quadgs.protocol.errors import LinkError
from quadgs.protocol.links.base import Link, LinkState

log = logging.getLogger(__name__)

DEFAULT_BAUD = 115200
READ_TIMEOUT_S = 0.05
WRITE_TIMEOUT_S = 0.5
RECONNECT_INTERVAL_S = 0.2
_READ_CHUNK = 4096


class SerialLink(Link):
    """A link over a serial device or a pyserial URL (``loop://``).

    Parameters
    ----------
    port : str
        A device path (``/dev/ttyUSB0``) or a pyserial URL (``loop://``).
    baud : int
        Rate [bit/s], 8N1.
    reconnect_interval_s : float
        Time [s] between attempts to reopen a device that is gone.
    """

    def __init__(
        self,
        port: str,
        baud: int = DEFAULT_BAUD,
        reconnect_interval_s: float = RECONNECT_INTERVAL_S,
    ) -> None:
        if not isinstance(baud, int) or isinstance(baud, bool) or baud <= 0:
            raise LinkError(f"baud rate must be a positive integer, got {baud!r}")
        super().__init__(baud=baud)
        self.port = port
        self.reconnect_interval_s = reconnect_interval_s
        self._serial: serial.SerialBase | None = None
        self._write_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __repr__(self) -> str:
        return f"SerialLink({self.port!r}, {self.baud})"

    def open(self) -> None:
        """Start the reader thread; the state turns UP once the device is open."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"serial {self.port}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the reader thread, close the device, join."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def _open_port(self) -> serial.SerialBase | None:
        options = {"baudrate": self.baud, "timeout": READ_TIMEOUT_S}
        options["write_timeout"] = WRITE_TIMEOUT_S
        if "://" not in self.port:
            options["exclusive"] = True  # a second program on the same XBee garbles both
        try:
            return serial.serial_for_url(self.port, **options)
        except (serial.SerialException, OSError, ValueError) as error:
            log.debug("%s: cannot open: %s", self, error)
            return None

    def _run(self) -> None:
        while not self._stop.is_set():
            port = self._open_port()
            if port is None:
                self._set_state(LinkState.DOWN)
                self._stop.wait(self.reconnect_interval_s)
                continue
            with self._write_lock:
                self._serial = port
            self._set_state(LinkState.UP)
            try:
                self._read_until_failure(port)
            finally:
                with self._write_lock:
                    self._serial = None
                    # the device may already be gone: nothing is left to release then
                    with contextlib.suppress(serial.SerialException, OSError):
                        port.close()
            self._set_state(LinkState.DOWN)
            if not self._stop.is_set():
                self._stop.wait(self.reconnect_interval_s)

    def _read_until_failure(self, port: serial.SerialBase) -> None:
        while not self._stop.is_set():
            try:
                data = port.read(min(max(1, port.in_waiting), _READ_CHUNK))
                if data and port.in_waiting:  # the rest of what arrived with the first byte
                    data += port.read(min(port.in_waiting, _READ_CHUNK))
            except (serial.SerialException, OSError, TypeError) as error:
                # TypeError: pyserial reading a port another thread closed under it
                log.info("%s: device lost: %s", self, error)
                return
            if data:
                self._received(data)

    def _write(self, data: bytes) -> bool:
        with self._write_lock:
            port = self._serial
            if port is None:
                return False
            try:
                return port.write(data) == len(data)
            except (serial.SerialException, OSError) as error:
                log.info("%s: write failed: %s", self, error)
                return False
