"""The viser page: fly, watch, record and replay one vehicle (``shared/notes/viser.md``).

Every tab gets its own controls, plots and 3D view (``client.gui``, ``client.scene``): one tab
is the pilot (:class:`~groundstation.control.ControlArbiter`), the others watch and may take
over. One pusher thread redraws every tab (instruments at :data:`INSTRUMENTS_HZ`, plots and
the 3D view at most at :data:`PUSH_HZ`). The tab's parts live in their
own modules: :mod:`.view` (one tab), :mod:`.controls`, :mod:`.tabs`, :mod:`.plots`,
:mod:`.scene` and :mod:`.readouts`.

KILL must survive viser's 50 ms control-panel throttle, which drops a click that another
input follows within 50 ms. The big red KILL button is therefore HTML of our own whose
``pointerdown`` presses the KILL hotkey (K), and hotkeys travel viser's unthrottled command
path; the station then re-sends KILL until telemetry shows the motors stopped. The same
trick gives the roll and pitch sliders their spring-back: releasing the pointer presses the
centring hotkey.
"""

from __future__ import annotations

import contextlib
import errno
import html
import io
import logging
import socket
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np
import viser

from quadgs.errors import QuadgsError
from quadgs.groundstation.analyze_panel import AnalysisRunner
from quadgs.groundstation.control import ControlArbiter
from quadgs.groundstation.controls import KEY_COMMANDS, KeyCommand
from quadgs.groundstation.fleet import Fleet
from quadgs.groundstation.fleet_panel import fleet_html
from quadgs.groundstation.gamepad import Kill, PilotRequest
from quadgs.groundstation.pilot_socket import PilotSocket
from quadgs.groundstation.plots import LINK_RX_COLUMN, LINK_TX_COLUMN
from quadgs.groundstation.readouts import recordings_html
from quadgs.groundstation.recorder import FlightRecorder
from quadgs.groundstation.station import Station, SwitchError
from quadgs.groundstation.view import TabView
from quadgs.groundstation.web_guard import GuardError, protect
from quadgs.protocol.firmwares import WIRE_FIRMWARES, capabilities

log = logging.getLogger(__name__)

#: Plots and 3D poses are redrawn at most this often [Hz] (viser.md: 10-25 Hz keeps up).
PUSH_HZ = 25.0
#: The pusher's tick [Hz]: every tab's instruments get a frame at each (a frame is about
#: 150 bytes on the pilot socket, not viser's), the 3D view and plots when theirs is due.
#: Twice the push rate: the page draws a frame per arrival, and arrivals 40 ms apart that
#: jitter share the page's frames, so at 25 Hz the horizon drew about 20 of them.
INSTRUMENTS_HZ = 50.0
#: Status, link and log text is refreshed this often [Hz].
TEXT_HZ = 5.0


class Dashboard:
    """The viser server for one :class:`~groundstation.station.Station`.

    Parameters
    ----------
    station : Station
        Started by the caller.
    host : str
        Address to bind; 127.0.0.1 unless the user asked otherwise.
    port : int
        TCP port; a busy port raises :class:`PortInUseError` (viser would take the next one).
    recorder : FlightRecorder or None
        The station's recorder, for the Record tab.
    truth : bool
        The vehicle is simulated: draw its ground truth.
    vehicle_label : str
        Shown in the panel title.
    arbiter : ControlArbiter or None
        Who holds control, shared with a MAVLink endpoint; a new one when ``None``.
    """

    def __init__(
        self,
        station: Station,
        host: str = "127.0.0.1",
        port: int = 8080,
        recorder: FlightRecorder | None = None,
        truth: bool = False,
        vehicle_label: str = "sim",
        arbiter: ControlArbiter | None = None,
    ) -> None:
        self.station = station
        self.recorder = recorder
        #: The Analyze panel's runner, shared by all tabs (one analysis at a time).
        self.analysis = AnalysisRunner()
        self.truth = truth
        self.vehicle_label = vehicle_label
        self.arbiter = ControlArbiter() if arbiter is None else arbiter
        #: The vehicles the station's zenoh session sees (:meth:`attach_fleet`), or None.
        self.fleet: Fleet | None = None
        #: Called with the new vehicle id after a switch (the session re-subscribes truth).
        self.on_switch: Callable[[str], None] | None = None
        # Held while a frame is drawn and while a switch rebuilds the tabs.
        self._drawing = threading.Lock()
        #: Wall clock minus the station's monotonic clock [s], for ``data-rx``.
        self.wall_offset_s = time.time() - station.clock()
        self.push_hz = PUSH_HZ
        self.instruments_hz = INSTRUMENTS_HZ
        self._views: dict[int, TabView] = {}
        self._views_lock = threading.Lock()
        self._stop = threading.Event()
        self._link_log: deque[tuple[float, float, float]] = deque(maxlen=int(60 * TEXT_HZ) + 1)
        self._push_times: deque[float] = deque(maxlen=200)
        self._push_errors = 0
        if not port_is_free(host, port):
            raise PortInUseError(f"port {port} on {host} is in use (--port chooses another)")
        # viser prints a banner (without the page's token) and "Server stopped" whatever
        # ``verbose`` says; quadgs prints the page's address itself.
        with _quiet():
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        if self.server.get_port() != port:  # taken between the check and viser's bind
            taken = self.server.get_port()
            self._stop_server()
            raise PortInUseError(
                f"port {port} on {host} is in use (viser would have taken {taken}; "
                "--port chooses another)"
            )
        self.port = port
        self.host = host
        try:
            self.guard = protect(self.server, host, port)
        except GuardError:
            self._stop_server()
            raise
        #: The pilot script's websocket (gamepad, on-screen stick, held keys).
        self.pilot_socket = PilotSocket(host, port, self._on_pilot)
        self.server.gui.configure_theme(show_share_button=False)
        self.server.scene.set_up_direction("+z")
        # Behind and to the right of the vehicle, looking at its hover height.
        self.server.initial_camera.position = (-1.2, -1.0, 0.95)
        self.server.initial_camera.look_at = (0.0, 0.0, 0.3)
        self._commands()
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self._pusher = threading.Thread(target=self._push_loop, name="quadgs-push", daemon=True)
        self._pusher.start()

    def attach_fleet(self, fleet: Fleet) -> None:
        """Show ``fleet`` in a Fleet tab of the tabs that connect from now on."""
        self.fleet = fleet

    def switch_vehicle(self, vehicle_id: str) -> str:
        """Show and fly ``vehicle_id`` of the fleet instead; returns what happened, in words.

        The station releases the vehicle it flew and claims the new one if a tab pilots; every
        tab is built again for the new vehicle's firmware.
        """
        rows = {} if self.fleet is None else {r.vehicle_id: r for r in self.fleet.rows()}
        row = rows.get(vehicle_id)
        if row is None or not row.alive:
            return f"Vehicle {vehicle_id} is not in the fleet now."
        previous = self.station.config.vehicle_id
        known = row.firmware in WIRE_FIRMWARES
        firmware = row.firmware if known else self.station.config.firmware
        try:
            self.station.switch_vehicle(vehicle_id, firmware)
        except SwitchError as error:
            return f"**Cannot switch:** {error}."
        self.truth = row.simulated
        self.vehicle_label = f"{vehicle_id} · {firmware}"
        if self.on_switch is not None:
            self.on_switch(vehicle_id)
        with self._views_lock:
            views = [view for view in self._views.values() if not view.closed]
        with self._drawing:
            for view in views:
                view.rebuild()
        guessed = "" if known else f" (its firmware is not known: {firmware} assumed)"
        return f"Now showing {vehicle_id}{guessed}; {previous} was released."

    @property
    def url(self) -> str:
        """The page's address (with the token the page needs beyond loopback)."""
        return self.guard.url

    def _commands(self) -> None:
        """viser's hotkey commands, one per :data:`~quadgs.groundstation.controls.KEY_COMMANDS`."""
        for spec in KEY_COMMANDS:
            command = self.server.gui.add_command(
                spec.label, description=spec.description, hotkey=spec.key
            )
            command.on_trigger(lambda event, k=spec: self._on_key(event, k))

    def _on_key(self, event, key: KeyCommand) -> None:
        if key.action == "kill":
            # Any tab may KILL, pilot or not.
            self.station.kill()
            self.station.log(f"KILL from tab {event.client_id}")
        elif key.action == "level":
            self._for_pilot(event, lambda v: v.centre())
        elif key.action in ("roll", "pitch"):
            self._for_pilot(event, lambda v: v.key_nudge(key.action, key.amount))
        elif key.action == "height_step":
            self._for_pilot(event, lambda v: self._bump(key.amount))
        elif key.action == "floor":
            self._for_pilot(event, lambda v: self.station.set_sticks(height_ref_m=0.0))

    def _on_pilot(self, tab_id: int, request: PilotRequest, step_s: float) -> None:
        if isinstance(request, Kill):
            self.station.kill()
            self.station.log(f"KILL from tab {tab_id} (pilot script)")
            return
        with self._views_lock:
            view = self._views.get(tab_id)
        if view is not None and not view.closed:
            view.on_pilot(request, step_s)

    def _bump(self, step_m: float) -> None:
        self.station.set_sticks(height_ref_m=self.station.sticks.height_ref_m + step_m)

    def _for_pilot(self, event, action: Callable[[TabView], None]) -> None:
        with self._views_lock:
            view = self._views.get(event.client_id)
        if view is not None and self.arbiter.may_fly(view.id) and self.station.in_control():
            action(view)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        with self._views_lock:
            pilot = self.arbiter.join(client.client_id)
        view = TabView(self, client)
        with self._views_lock:
            self._views[client.client_id] = view
        if pilot:
            self.station.pilot_present(True)
            self.station.log(f"tab {client.client_id} holds control")

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._views_lock:
            view = self._views.pop(client.client_id, None)
            lost = self.arbiter.leave(client.client_id)
        self.pilot_socket.forget(client.client_id)
        if view is not None:
            view.closed = True
        if lost:
            self.station.pilot_present(False)
            self.station.log(
                f"the pilot's tab {client.client_id} closed: roll and pitch centred, height held"
                + (
                    "; the vehicle's failsafe lands it"
                    if capabilities(self.station.config.firmware).has_heartbeat
                    else ""
                )
            )

    def take_over(self, view: TabView) -> None:
        """``view``'s tab becomes the pilot; the previous pilot's tab is told."""
        with self._views_lock:
            previous = self.arbiter.take_over(view.id)
            old = self._views.get(previous) if previous is not None else None
        # Explicit: from whichever station holds the vehicle, too.
        reply = self.station.take_control()
        self.station.log(f"tab {view.id} took control")
        taken = reply is None or reply.granted
        view._apply_pilot(taken)
        view.say("" if taken else f"**Not taken:** {reply.reason}.")
        if old is not None:
            old._apply_pilot(False)
            old.notify("Control taken", f"tab {view.id} took control; this tab now watches")

    def live_window(self, seconds: float, now_s: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The live telemetry of the last ``seconds``, x in seconds relative to now."""
        columns = self.station.window(seconds)
        x = columns["rx_s"] - now_s
        if self._link_log and len(x):
            link = np.array(self._link_log)
            columns[LINK_RX_COLUMN] = np.interp(columns["rx_s"], link[:, 0], link[:, 1])
            columns[LINK_TX_COLUMN] = np.interp(columns["rx_s"], link[:, 0], link[:, 2])
        return x, columns

    def _push_loop(self) -> None:
        next_push = time.monotonic()
        next_text = next_push
        while not self._stop.is_set():
            now = time.monotonic()
            if now < next_push:
                self._stop.wait(next_push - now)
                continue
            next_push = max(next_push + 1.0 / INSTRUMENTS_HZ, now)
            with self._views_lock:
                views = list(self._views.values())
            text_due = now >= next_text
            if text_due:
                next_text = now + 1.0 / TEXT_HZ
            try:
                self._draw(views, now, text_due)
            except Exception:  # the page must keep drawing whatever one frame did
                self._push_errors += 1
                if self._push_errors == 1:
                    log.exception("dashboard: drawing failed (logged once; drawing goes on)")
            self._push_times.append(now)

    def _draw(self, views: list[TabView], now: float, text_due: bool) -> None:
        """One frame: plots and 3D of every tab, and their text when it is due."""
        with self._drawing:
            for view in views:
                if view.closed:
                    continue
                if self.arbiter.may_fly(view.id):
                    view.expire_keys(now)
                view.push(now)
            if text_due:
                self._refresh_text(views, now)
            self.server.flush()

    def _refresh_text(self, views: list[TabView], now: float) -> None:
        status = self.station.status()
        self._link_log.append((now, status.rx_Bps, status.tx_Bps))
        if self.recorder is not None:
            self.recorder.flush_if_due()
        lines = list(self.station.messages)[-40:]
        log = "<br>".join(
            f'<span style="color:#888">{t - now:7.1f} s</span> {html.escape(text)}'
            for t, text in reversed(lines)
        )
        log = f'<div style="font:12px ui-monospace,monospace">{log or "nothing yet"}</div>'
        infos = [] if self.recorder is None else self.recorder.recordings()
        listing = recordings_html(infos)
        names = [i.path.name for i in infos if i.problem is None]
        fleet = (
            ""
            if self.fleet is None
            else fleet_html(self.fleet.rows(), self.station.config.vehicle_id)
        )
        for view in views:
            if not view.closed:
                view.refresh_text(status, log, listing, names, fleet)

    def close(self) -> None:
        """Stop the pusher and the web server (the station is the caller's to close)."""
        self._stop.set()
        self._pusher.join(timeout=2.0)
        self.analysis.close()
        self.pilot_socket.close()
        self._stop_server()

    def _stop_server(self) -> None:
        with _quiet():
            self.server.stop()


class PortInUseError(QuadgsError, OSError):
    """The dashboard's port is taken."""


def port_is_free(host: str, port: int) -> bool:
    """Whether a TCP server could listen on ``host``:``port`` now (bound and let go again).

    viser would move to the next port silently; asking first lets the user hear why. An
    address this machine does not have raises :class:`PortInUseError` with the reason.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        # As asyncio's servers do: a port left in TIME_WAIT by a previous run is free.
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as error:
            if error.errno == errno.EADDRINUSE:
                return False
            raise PortInUseError(f"cannot serve on {host}:{port}: {error.strerror}") from None
    return True


def _quiet() -> contextlib.AbstractContextManager:
    """Standard output swallowed while viser prints what quadgs says itself."""
    return contextlib.redirect_stdout(io.StringIO())
