"""Helpers for the dashboard's browser tests and benchmarks: the real ``quadgs`` process,
an independent zenoh observer of the simulated vehicle, and Debian's chromium.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from quadgs.protocol.downlink import FullTelemetry, TelemetryDecoder
from quadgs.protocol.links.zenoh_keys import downlink_key, truth_key, zenoh_config

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
REPO = Path(__file__).resolve().parents[1]
#: viser's control panel sends only the last input of each 50 ms (viser.md): two inputs a
#: test means as two are kept this far apart. Where the vehicle shows that an input arrived
#: (a height: :func:`set_height_seen`) tests wait on that instead; for a dropdown pick or a
#: replay button nothing the server shows tells a test that the input arrived before the
#: next one is made, so there this is a pause, not a wait on a condition.
INPUT_GAP_S = 0.3
#: How long a page text may take to show [ms]: the page redraws its text at 5 Hz, but on
#: this shared machine (load 20-36 on two cores) a frame can take seconds.
PAGE_WAIT_MS = 15_000
#: A generous deadline for KILL to show in the vehicle's telemetry [s]: whether it stops the
#: motors is what the browser tests check; how fast is benchmarks/bench_gs_kill_path.py's.
KILL_DEADLINE_S = 10.0


def free_port() -> int:
    """A TCP port on 127.0.0.1 nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class DashboardProcess:
    """``quadgs`` (the dashboard on its built-in simulated vehicle) as a child process."""

    proc: subprocess.Popen
    url: str
    endpoint: str
    output: list[str] = field(default_factory=list)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode

    def cpu_s(self) -> float:
        """User + system CPU time [s] the process has used so far (/proc)."""
        with open(f"/proc/{self.proc.pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        ticks = os.sysconf("SC_CLK_TCK")
        return (int(fields[11]) + int(fields[12])) / ticks


def start_dashboard(extra: list[str] = (), timeout_s: float = 60.0) -> DashboardProcess:
    """Run ``quadgs --port P --sim-listen tcp/127.0.0.1:Z`` and wait until the page answers."""
    port, zport = free_port(), free_port()
    endpoint = f"tcp/127.0.0.1:{zport}"
    cmd = [sys.executable, "-m", "quadgs.cli", "--port", str(port), "--sim-listen", endpoint]
    proc = subprocess.Popen(
        [*cmd, *extra],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    dash = DashboardProcess(proc, "", endpoint)
    found = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            dash.output.append(line.rstrip())
            match = re.search(r"dashboard on (http://\S+)", line)
            if match:
                dash.url = match.group(1)
                found.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        deadline = time.monotonic() + timeout_s
        while not found.wait(0.1):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("quadgs did not start:\n" + "\n".join(dash.output))
        try:
            # an HTTP probe, not bare TCP (viser logs a traceback for a bare connect)
            with urllib.request.urlopen(dash.url, timeout=10) as reply:
                status = reply.status
        except OSError as error:
            raise RuntimeError(f"quadgs did not answer {dash.url}: {error}") from error
        if status != 200:
            raise RuntimeError(f"quadgs answered {dash.url} with HTTP {status}")
    except BaseException:
        # Whatever failed (the probe, a timeout, Ctrl-C): the child must not outlive us
        # holding its ports; stop() terminates, kills if need be, and reaps it.
        dash.stop()
        raise
    return dash


@dataclass
class Line:
    """A telemetry line as an outside observer received it."""

    wall_s: float
    values: dict[str, float]


class VehicleObserver:
    """An independent zenoh session on the simulated vehicle: its downlink and its truth."""

    def __init__(self, endpoint: str, vehicle_id: str = "sim") -> None:
        import zenoh

        self._session = zenoh.open(zenoh_config(connect=[endpoint], role="station"))
        self._decoder = TelemetryDecoder()
        self._lock = threading.Lock()
        self.lines: list[Line] = []
        self.truth: list[tuple[float, dict]] = []
        self._subs = [
            self._session.declare_subscriber(downlink_key(vehicle_id), self._on_downlink),
            self._session.declare_subscriber(truth_key(vehicle_id), self._on_truth),
        ]

    def _on_downlink(self, sample) -> None:
        now = time.time()
        parsed = self._decoder.feed(sample.payload.to_bytes())
        with self._lock:
            for item in parsed:
                if isinstance(item, FullTelemetry):
                    self.lines.append(Line(now, item.values))
            del self.lines[:-5000]

    def _on_truth(self, sample) -> None:
        now = time.time()
        truth = json.loads(sample.payload.to_bytes())
        with self._lock:
            self.truth.append((now, truth))
            del self.truth[:-5000]

    def wait_line(
        self, predicate: Callable[[dict[str, float]], bool], timeout_s: float, after_s: float = 0.0
    ) -> Line | None:
        """The first full line received after wall time ``after_s`` that satisfies ``predicate``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                for line in self.lines:
                    if line.wall_s >= after_s and predicate(line.values):
                        return line
            time.sleep(0.01)
        return None

    def wait_truth(
        self, predicate: Callable[[dict], bool], timeout_s: float, after_s: float = 0.0
    ) -> dict | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                for wall, truth in self.truth:
                    if wall >= after_s and predicate(truth):
                        return truth
            time.sleep(0.02)
        return None

    def latest(self) -> dict[str, float] | None:
        with self._lock:
            return self.lines[-1].values if self.lines else None

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._session.close()


def motors_stopped(values: dict[str, float]) -> bool:
    return values["armed"] == 0 and all(values[f"pwm{i}"] == 0 for i in range(1, 5))


def launch_chromium(playwright):
    """Debian's chromium, headless (never a downloaded browser)."""
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)


def open_dashboard_page(
    browser, url: str, timeout_s: float = 30.0, size: tuple[int, int] = (1600, 1000)
):
    """A new tab on the dashboard, returned once its controls are usable.

    Software WebGL costs CPU in proportion to the pixels: watching tabs can be small.
    """
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    page.goto(url)
    page.locator("#quadgs-kill").wait_for(timeout=timeout_s * 1e3)
    slider(page, "Height [m]").wait_for(state="attached", timeout=timeout_s * 1e3)
    return page


def slider(page, label: str):
    """The thumb of the viser slider labelled ``label``."""
    label_element = page.locator("label", has_text=re.compile(rf"^{re.escape(label)}$")).first
    label_element.wait_for()
    target = label_element.get_attribute("for")
    return page.locator(f'[id="{target}"] [role=slider]')


def kill_from_page(page) -> float:
    """Press the page's KILL button as a pointer does; returns the page's event time [s]."""
    return page.evaluate(
        """() => {
            const b = document.getElementById('quadgs-kill');
            b.dispatchEvent(new PointerEvent('pointerdown', {bubbles: true}));
            return window.__quadgsKill / 1000;
        }"""
    )


def set_height(page, height_m: float) -> None:
    """Type a height [m] into the height slider's number box (what a user can do too)."""
    thumb = slider(page, "Height [m]")
    box = thumb.locator("xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]//input").last
    box.fill(f"{height_m:g}")
    box.press("Enter")


def set_height_seen(page, vehicle: VehicleObserver, height_m: float, timeout_s: float = 15.0):
    """:func:`set_height`, then wait until the vehicle's telemetry shows that height reference.

    The station streams the stick while a tab flies, so the vehicle showing the height says
    the input left viser's 50 ms input window: the next input cannot replace it (a wait on a
    condition where :data:`INPUT_GAP_S` would be a pause). Returns the line, or None.
    """
    set_height(page, height_m)
    return vehicle.wait_line(
        lambda v: abs(v["z_ref"] - height_m) < 0.006, timeout_s=timeout_s, after_s=time.time()
    )


def press(page, name: str) -> None:
    """Click the button ``name`` by a DOM click event: the same handlers as a mouse click,
    without Playwright's actionability waits (about 1.5 s each at a few frames per second)."""
    page.get_by_role("button", name=name, exact=True).dispatch_event("click")


def plot_data(page, title: str) -> list[list[float]] | None:
    """The series the page's uPlot chart ``title`` draws now (x first), or None if none.

    Read from viser's own test point (``window.__viserTestpoints.uplots``), the chart objects
    the page draws with.
    """
    return page.evaluate(
        """(title) => {
            const charts = Object.values(window.__viserTestpoints?.uplots ?? {});
            const hit = charts.find(c => c.chart.root.querySelector('.u-title')?.textContent
                                         === title);
            return hit ? hit.chart.data.map(s => Array.from(s)) : null;
        }""",
        title,
    )
