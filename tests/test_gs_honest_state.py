"""Honest state: a lost link shows the last known state as such, said once in the terminal.

The station on a real pty (pyserial) that is unplugged; then the real ``quadgs`` flying a
separate ``quadgs vehicle`` process that is killed, probed with a bare TCP connect and with
a foreign-Origin websocket handshake, its terminal output read as a user would.
"""

from __future__ import annotations

import logging
import socket
import subprocess
import sys
import threading
import time

from quadgs.groundstation.readouts import status_html
from quadgs.groundstation.state_text import armed_text, control_text
from quadgs.groundstation.station import Station, StationConfig
from quadgs.protocol.links import LinkState, open_link
from tests.gs_support import REPO, free_port
from tests.test_gs_station import full_line
from tests.test_gs_web_guard import _request


def _wait(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.02)


def test_unplugged_link_shows_the_last_seen_state_and_logs_once(pty_device, caplog):
    caplog.set_level(logging.INFO, logger="quadgs")
    station = Station(
        open_link(f"serial://{pty_device.path}?baud=115200"),
        StationConfig(firmware="v2", source="serial", baud=115200),
    )
    station.start()
    try:
        assert station.link.wait_for_state(LinkState.UP, 5.0)
        for k in range(20):
            pty_device.write(full_line(k, armed=True))
        _wait(lambda: station.status().armed is True, 5.0, "no armed telemetry")
        assert armed_text(station.status()) == ("ARMED", "armed")
        pty_device.unplug()
        assert station.link.wait_for_state(LinkState.DOWN, 2.0)
        _wait(lambda: (station.status().link_down_s or 0) > 0.0, 2.0, "no link-down time")
        text, kind = armed_text(station.status())
        assert text.startswith("link down") and text.endswith("s: last seen ARMED"), text
        assert kind == "unknown"
        html = status_html(station.status(), pilot=False, holder=1, me=3)
        assert "last seen ARMED" in html and ">ARMED<" not in html
        assert "tab 1 flies; you are tab 3" in html
    finally:
        station.close()
    downs = [r for r in caplog.records if r.getMessage().startswith("link down")]
    assert [r.getMessage() for r in downs] == ["link down: sim, last seen ARMED"]


def test_stale_telemetry_on_a_link_that_stays_up_is_history():
    from tests.test_gs_page import status  # the page tests' StationStatus builder

    assert armed_text(status(armed=True, last_line_age_s=0.05)) == ("ARMED", "armed")
    text, kind = armed_text(status(armed=True, last_line_age_s=3.2))
    assert (text, kind) == ("no telemetry 3 s: last seen ARMED", "unknown")
    assert control_text(2, 2) == "you fly (tab 2)" and control_text(2, None).startswith("nobody")


class _Output:
    """A child process's merged output, collected on a thread."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._thread.start()

    def _read(self, proc) -> None:
        for line in proc.stdout:
            self.lines.append(line.rstrip())

    def wait_for(self, words: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for line in self.lines:
                if words in line:
                    return line
            time.sleep(0.05)  # polling the reader thread's lines until the deadline
        raise AssertionError(f"no {words!r} in:\n" + "\n".join(self.lines))


def _spawn(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "quadgs.cli", *args],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def test_the_real_dashboard_says_link_down_once_and_probes_in_one_line():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    port = free_port()
    vehicle = _spawn("vehicle", "--listen", endpoint)
    dash = _spawn("--zenoh", endpoint, "--port", str(port))
    try:
        out = _Output(dash)
        out.wait_for("dashboard on", 90.0)
        out.wait_for("link up", 60.0)
        # A foreign page's websocket, then a bare port probe.
        foreign = {"Host": f"127.0.0.1:{port}", "Origin": "http://evil.example"}
        assert _request(port, foreign).startswith("HTTP/1.1 403")
        out.wait_for("web: refused", 10.0)
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass
        out.wait_for("without a valid request", 10.0)
        vehicle.kill()
        vehicle.wait(10)
        out.wait_for("link down", 10.0)
        # A marker after it: a repeated "link down" would have come before the marker's line.
        assert _request(port, foreign).startswith("HTTP/1.1 403")
        _wait(lambda: sum("web: refused" in s for s in out.lines) == 2, 10.0, "no marker")
        lines = list(out.lines)
    finally:
        for proc in (dash, vehicle):
            if proc.poll() is None:
                proc.terminate()
                proc.wait(10)
    assert not any("Traceback" in line for line in lines), "\n".join(lines)
    assert len([s for s in lines if "link down" in s]) == 1, "\n".join(lines)
    assert len([s for s in lines if "without a valid request" in s]) == 1, "\n".join(lines)
