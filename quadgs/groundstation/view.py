"""Everything one browser tab of the dashboard shows, and its input handlers.

A :class:`TabView` composes the parts (:mod:`~quadgs.groundstation.controls`,
:mod:`~quadgs.groundstation.tabs`, :mod:`~quadgs.groundstation.plots`,
:mod:`~quadgs.groundstation.scene`) and decides what the tab's input does: only the pilot's
tab flies (:class:`~quadgs.groundstation.control.ControlArbiter`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
import viser

from quadgs.errors import QuadgsError
from quadgs.groundstation.control import kill_capability
from quadgs.groundstation.controls import (
    KEY_ANGLE_RAD,
    KEY_HOLD_S,
    REPLAY_TIME,
    PilotHandlers,
    build_pilot_controls,
)
from quadgs.groundstation.fleet_panel import NO_VEHICLE, pick_options
from quadgs.groundstation.gamepad import (
    Arm,
    FrameReport,
    Lost,
    PilotRequest,
    StickInput,
    next_sticks,
)
from quadgs.groundstation.instruments import instrument_frame
from quadgs.groundstation.pilot_panel import pilot_html
from quadgs.groundstation.plots import OVERLAY_PHI_COLUMN, OVERLAY_THETA_COLUMN
from quadgs.groundstation.readouts import flown_html, link_html, readout_html, status_html
from quadgs.groundstation.replay import Replay
from quadgs.groundstation.scene import VehicleScene
from quadgs.groundstation.scene_rate import next_scene_hz
from quadgs.groundstation.station import StationStatus
from quadgs.groundstation.tabs import (
    HOW_TO_FLY,
    HOW_TO_FLY_THESIS,
    RecordHandlers,
    TabsLayout,
    build_tabs,
    live_mode_text,
)
from quadgs.protocol.errors import RecordingError
from quadgs.protocol.firmwares import capabilities

if TYPE_CHECKING:
    from quadgs.groundstation.analyze_panel import AnalysisRunner
    from quadgs.groundstation.control import ControlArbiter
    from quadgs.groundstation.fleet import Fleet
    from quadgs.groundstation.pilot_socket import PilotSocket
    from quadgs.groundstation.recorder import FlightRecorder
    from quadgs.groundstation.station import Station


class Dashboard(Protocol):
    """What a tab needs of the dashboard that holds it (:class:`~.app.Dashboard` is one).

    Declared here rather than imported, so the page's server and its tabs do not import each
    other.
    """

    station: Station
    recorder: FlightRecorder | None
    arbiter: ControlArbiter
    analysis: AnalysisRunner
    fleet: Fleet | None
    pilot_socket: PilotSocket
    truth: bool
    vehicle_label: str
    wall_offset_s: float
    push_hz: float
    instruments_hz: float

    def take_over(self, view: TabView) -> None: ...

    def switch_vehicle(self, vehicle_id: str) -> str: ...

    def live_window(
        self, seconds: float, now_s: float
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]: ...


#: Slider input arriving this soon after a spring-back is the release's stale echo [s].
SPRING_ECHO_S = 0.2
#: The plots and the numbers above them are redrawn at most this often [Hz]; the 3D view at
#: the rate its page affords (scene_rate.py), the instruments at every tick of the pusher.
#: Each uPlot redraw costs the page a layout and a canvas repaint: six charts at the push
#: rate halved a software-rendered page's frame rate.
PLOT_HZ = 10.0


@dataclass
class _KeyHold:
    """A keyboard nudge: the stick value and when it springs back [s]."""

    value_rad: float = 0.0
    until_s: float = 0.0


def overlay(name: str, replay: Replay) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch [rad] of estimator ``name`` run over the replayed recording."""
    from quadgs.reproduce.estimators import run_estimator

    phi, theta, _ = run_estimator(name, replay.recording)
    return np.asarray(phi, dtype=float), np.asarray(theta, dtype=float)


class TabView:
    """One browser tab: its controls, tabs, plots and 3D view, and what its input does."""

    def __init__(self, dash: Dashboard, client: viser.ClientHandle) -> None:
        self.dash = dash
        self.client = client
        self.id = client.client_id
        self.replay: Replay | None = None
        self.closed = False
        self.window_s = 10.0
        self.spring_echo_until_s = 0.0
        self._sent: dict[str, str] = {}
        self._plots_due_s = -math.inf
        self.last_ui_sticks = None
        #: The pilot script reported its pad gone; the stream was stopped for the failsafe.
        self.pad_lost = False
        #: How often this tab's 3D view is redrawn [Hz] (scene_rate.py: the page's reports).
        self.scene_hz = dash.push_hz
        self._scene_due_s = -math.inf
        self.last_pilot = self._pilot()
        #: Whether this station held its vehicle at the last refresh (a loss is told once).
        self.last_in_control = dash.station.in_control()
        self.keys = {"roll": _KeyHold(), "pitch": _KeyHold()}
        self._build()

    # -- layout ----------------------------------------------------------------------------

    def _build(self) -> None:
        dash, gui = self.dash, self.client.gui
        firmware = dash.station.config.firmware
        caps = capabilities(firmware)
        gui.configure_theme(
            show_share_button=False,
            control_width="large",
            brand_color=(48, 102, 190),
            titlebar_content=None,
        )
        gui.set_panel_label(f"quadgs · {dash.vehicle_label}")
        gui.main_panel.dock_left()
        # Which vehicle this page flies, large: a fleet has several on one screen's Fleet tab.
        self.flown = gui.add_html("")
        self.status = gui.add_html("")
        self.pilot = build_pilot_controls(
            gui,
            dash.station.sticks,
            kill_capability(firmware) + " Key: K.",
            firmware=firmware,
            can_arm=caps.has_arm,
            has_release=not caps.has_kill,
            pilot_panel=pilot_html(dash.pilot_socket.port, dash.pilot_socket.register(self.id)),
            on=PilotHandlers(
                self._on_take,
                self._on_arm,
                self._on_release,
                self._on_height,
                self._on_roll,
                self._on_pitch,
            ),
        )
        self.tabs = build_tabs(
            gui,
            dash.station,
            dash.recorder,
            dash.analysis,
            TabsLayout(
                help_text=HOW_TO_FLY if caps.has_arm else HOW_TO_FLY_THESIS,
                profiles=caps.profiles if caps.telemetry_settable else (),
                truth=dash.truth,
                window_s=self.window_s,
                on_telemetry=self._on_telemetry,
                on_window=self._on_window,
                on_kill_all=self._on_kill_all if dash.fleet is not None else None,
                on_switch=self._on_switch,
                record=RecordHandlers(
                    self._on_record,
                    self._on_load,
                    self._on_play,
                    self._on_seek,
                    self._on_live,
                    self._on_overlay,
                ),
            ),
        )
        self.scene = VehicleScene(self.client.scene, dash.truth)
        self._apply_pilot(self._pilot())

    def rebuild(self) -> None:
        """Build the tab again for the vehicle the station flies now (after a switch)."""
        self.client.gui.reset()
        self.client.scene.reset()
        self._sent = {}
        self.last_ui_sticks = None
        self.replay = None
        self.last_pilot = self._pilot()
        self.last_in_control = self.dash.station.in_control()
        self._build()

    # -- pilot or watcher -----------------------------------------------------------------

    def _apply_pilot(self, pilot: bool) -> None:
        self.pilot.take.visible = not pilot
        for handle in self.pilot.sticks:
            handle.disabled = not pilot
        if capabilities(self.dash.station.config.firmware).has_arm:
            self.pilot.arm.disabled = not pilot

    def notify(self, title: str, body: str, colour: str = "blue") -> None:
        self.client.add_notification(title, body, auto_close_seconds=6.0, color=colour)

    def say(self, text: str) -> None:
        self.pilot.message.content = text

    # -- input -----------------------------------------------------------------------------

    def _pilot(self, in_control: bool | None = None) -> bool:
        """This tab flies: it is the dashboard's pilot, and the station holds the vehicle.

        After this tab's pad was lost the station let the vehicle go so that its failsafe
        lands it; while no other station took it, this tab still flies: its pilot's next
        input (the pad back, ARM, a stick) claims the vehicle again.

        Parameters
        ----------
        in_control : bool or None
            The station's :meth:`~quadgs.groundstation.station.Station.in_control`, if the
            caller has it already.
        """
        if not self.dash.arbiter.may_fly(self.id):
            return False
        station = self.dash.station
        if in_control is None:
            in_control = station.in_control()
        return in_control or (self.pad_lost and station.control_free())

    def _on_take(self, event: viser.GuiEvent) -> None:
        self.dash.take_over(self)

    def _on_arm(self, event: viser.GuiEvent) -> None:
        if not self._pilot():
            self.say("Only the tab that holds control can ARM: take control first.")
            return
        self.resume_after_pad_loss()
        decision = self.dash.station.arm()
        if decision.accepted:
            self.say("")
        else:
            self.say(f"**ARM refused:** {decision.reason}.")
            self.notify("ARM refused", decision.reason, "red")

    def _on_release(self, event: viser.GuiEvent) -> None:
        if self._pilot():
            self.dash.station.release_kill()

    def _stick_input(self, event: viser.GuiEvent) -> bool:
        """Whether a slider event is the pilot's own input (not ours, not stale)."""
        mine = event.client is not None and self._pilot()
        if mine:
            self.resume_after_pad_loss()
        return mine

    def _on_height(self, event: viser.GuiEvent) -> None:
        if self._stick_input(event):
            self.dash.station.set_sticks(height_ref_m=float(self.pilot.height.value))

    def _on_roll(self, event: viser.GuiEvent) -> None:
        if self._stick_input(event) and time.monotonic() >= self.spring_echo_until_s:
            roll_rad = math.radians(float(self.pilot.roll.value))
            self.dash.station.set_sticks(roll_ref_rad=roll_rad)

    def _on_pitch(self, event: viser.GuiEvent) -> None:
        if self._stick_input(event) and time.monotonic() >= self.spring_echo_until_s:
            pitch_rad = math.radians(float(self.pilot.pitch.value))
            self.dash.station.set_sticks(pitch_ref_rad=pitch_rad)

    def on_pilot(self, request: PilotRequest, step_s: float) -> None:
        """A request of this tab's pilot script (gamepad, on-screen stick, held keys); KILL is
        the dashboard's (any tab may KILL)."""
        station = self.dash.station
        if isinstance(request, FrameReport):  # any tab, pilot or not
            self.scene_hz = next_scene_hz(
                self.scene_hz, request.sent_fps, request.drawn_fps, self.dash.push_hz
            )
            return
        if isinstance(request, Lost):
            if self._pilot() and not self.pad_lost:
                self.pad_lost = True
                station.pilot_present(False)
                station.log(f"tab {self.id}: {request.why}: roll and pitch centred, height held")
                self.say(
                    f"**{request.why}:** roll and pitch centred; the vehicle's failsafe takes over."
                )
            return
        if not self._pilot():
            return
        if isinstance(request, StickInput):
            self.resume_after_pad_loss()
            new = next_sticks(station.sticks, request, step_s)
            station.set_sticks(new.roll_ref_rad, new.pitch_ref_rad, new.height_ref_m)
        elif isinstance(request, Arm):
            if not request.down:
                self.say("**ARM refused:** hold the height stick fully down to ARM.")
                return
            station.set_sticks(height_ref_m=0.0)
            self.resume_after_pad_loss()
            decision = station.arm()
            self.say("" if decision.accepted else f"**ARM refused:** {decision.reason}.")

    def resume_after_pad_loss(self) -> None:
        """The pilot flies again after a lost pad (any input of theirs): stream again."""
        if self.pad_lost:
            self.pad_lost = False
            self.dash.station.pilot_present(True)
            self.say("")

    def centre(self) -> None:
        """Spring back: roll and pitch to level (pointer released, or key 5 / H)."""
        self.spring_echo_until_s = time.monotonic() + SPRING_ECHO_S
        for hold in self.keys.values():
            hold.until_s = 0.0
        self.dash.station.set_sticks(roll_ref_rad=0.0, pitch_ref_rad=0.0)

    def key_nudge(self, axis: str, sign: float) -> None:
        """Tilt ``axis`` (``roll`` or ``pitch``) by half the stick range for a moment."""
        hold = self.keys[axis]
        hold.value_rad = sign * KEY_ANGLE_RAD
        hold.until_s = time.monotonic() + KEY_HOLD_S
        self.dash.station.set_sticks(**{f"{axis}_ref_rad": hold.value_rad})

    def expire_keys(self, now_s: float) -> None:
        """Return the sticks of nudges whose hold ran out to level."""
        for axis, hold in self.keys.items():
            if hold.until_s and now_s >= hold.until_s:
                hold.until_s = 0.0
                self.dash.station.set_sticks(**{f"{axis}_ref_rad": 0.0})

    def _on_telemetry(self, event: viser.GuiEvent) -> None:
        if not self._pilot():
            self.say("Only the tab that holds control can change the telemetry: take control.")
            return
        link = self.tabs.link
        decision = self.dash.station.request_telemetry(
            link.profile.value == "full", int(link.divider.value)
        )
        self.say(decision.reason if decision.accepted else f"**Refused:** {decision.reason}.")

    def _on_record(self, event: viser.GuiEvent) -> None:
        recorder = self.dash.recorder
        if recorder is None:
            return
        if recorder.recording:
            path = recorder.stop()
            self.dash.station.log(f"recording stopped: {path.name if path else 'nothing written'}")
            return
        try:
            recorder.start()
        except RecordingError as error:
            self.say(f"**Cannot record:** {error}")
            return
        self.dash.station.log("recording started")

    def _on_window(self, event: viser.GuiEvent) -> None:
        self.window_s = float(self.tabs.plots.window.value)
        if self.replay is None:
            self.tabs.plots.mode.content = live_mode_text(self.window_s)

    # -- replay ----------------------------------------------------------------------------

    def _on_load(self, event: viser.GuiEvent) -> None:
        recorder = self.dash.recorder
        name = self.tabs.record.pick.value
        if recorder is None or name == "(none)":
            self.say("No recording chosen.")
            return
        try:
            replay = Replay.open(str(recorder.directory / name))
        except (RecordingError, OSError) as error:
            self.say(f"**Cannot replay:** {error}")
            return
        self.replay = replay
        record = self.tabs.record
        record.cursor.max = max(replay.duration_s, REPLAY_TIME.step)
        record.cursor.value = 0.0
        record.cursor.disabled = False
        record.play.disabled = False
        replay.play(time.monotonic())
        self.tabs.plots.mode.content = f"**Replay** of `{name}` ({replay.duration_s:.1f} s)"
        self._apply_overlay()

    def _on_overlay(self, event: viser.GuiEvent) -> None:
        if event.client is not None:
            self._apply_overlay()

    def _apply_overlay(self) -> None:
        """Run the chosen chapter-9 estimator over the replayed recording and plot it."""
        pick = self.tabs.record.overlay_pick
        shown = self.tabs.plots.overlay.handle
        name = "(none)" if pick is None else pick.value
        if self.replay is None or name == "(none)":
            shown.visible = False
            return
        try:
            phi, theta = overlay(name, self.replay)
        except QuadgsError as error:
            self.say(f"**No overlay:** {error}")
            shown.visible = False
            return
        self.replay.data[OVERLAY_PHI_COLUMN] = phi
        self.replay.data[OVERLAY_THETA_COLUMN] = theta
        shown.visible = True
        self.say(f"Overlay: the {name} estimator run over this recording.")

    def _on_play(self, event: viser.GuiEvent) -> None:
        if self.replay is None:
            return
        now = time.monotonic()
        if self.replay.playing:
            self.replay.pause(now)
        else:
            self.replay.play(now)

    def _on_seek(self, event: viser.GuiEvent) -> None:
        if self.replay is not None and event.client is not None:
            self.replay.seek(float(self.tabs.record.cursor.value), time.monotonic())

    def _on_live(self, event: viser.GuiEvent) -> None:
        self.replay = None
        record = self.tabs.record
        self.tabs.plots.overlay.handle.visible = False
        record.cursor.disabled = True
        record.play.disabled = True
        self.tabs.plots.mode.content = live_mode_text(self.window_s)

    # -- drawing ---------------------------------------------------------------------------

    def _send(self, key: str, handle, content: str) -> None:
        """Set ``handle``'s content when it differs from what this tab was last sent."""
        if self._sent.get(key) != content:
            handle.content = content
            self._sent[key] = content

    def push(self, now_s: float) -> None:
        """Send the instruments a frame; redraw the 3D view and the plots when they are due,
        from the live station or the replay."""
        if self.replay is None:
            x, columns = self.dash.live_window(self.window_s, now_s)
            latest = {name: values[-1] for name, values in columns.items() if len(values)}
        else:
            x, columns = self.replay.window(self.window_s, now_s)
            latest = self.replay.at(now_s)
        self.dash.pilot_socket.send_to(self.id, {"instruments": instrument_frame(latest)})
        if now_s >= self._scene_due_s:
            # Half a tick early: at the fastest rate every due push is taken, whatever the
            # jitter of the pusher's wake-ups.
            hz = min(self.scene_hz, self.dash.push_hz)
            self._scene_due_s = now_s + 1.0 / hz - 0.5 / self.dash.instruments_hz
            self.scene.show(latest)
            self.scene.show_trail(x, columns, now_s)
        if now_s < self._plots_due_s:
            return
        self._plots_due_s = now_s + 1.0 / PLOT_HZ
        for plot in self.tabs.plots.plots:
            plot.push(x, columns)
        wall_offset_s = self.dash.wall_offset_s if self.replay is None else None
        self._send("readout", self.tabs.plots.readout, readout_html(latest, wall_offset_s))

    def _on_switch(self, _event) -> None:
        # Any tab: the station (every tab of it) then shows and flies the vehicle chosen.
        choice = self.tabs.fleet.pick.value
        if choice in (NO_VEHICLE, self.dash.station.config.vehicle_id):
            self.say(f"Already showing {choice}." if choice != NO_VEHICLE else "No vehicle chosen.")
            return
        self.say(self.dash.switch_vehicle(choice))

    def _on_kill_all(self, _event) -> None:
        # Any tab, pilot or not: stopping every vehicle never waits for control.
        self.dash.station.kill()
        stopped = self.dash.fleet.kill_all()
        self.dash.station.log(f"tab {self.id}: KILL ALL sent to {', '.join(stopped) or 'none'}")

    def refresh_text(
        self,
        status: StationStatus,
        log: str,
        listing: str,
        recordings: list[str],
        fleet: str = "",
    ) -> None:
        """Status badges, link table, log, recordings and fleet lists; sent when changed."""
        if self.tabs.fleet is not None:
            self._send("fleet", self.tabs.fleet.listing, fleet)
            rows = [] if self.dash.fleet is None else self.dash.fleet.rows()
            options = pick_options(rows, status.vehicle_id)
            if tuple(self.tabs.fleet.pick.options) != options:
                self.tabs.fleet.pick.options = options
        holder = self.dash.arbiter.holder
        pilot = self._pilot(status.in_control)
        if pilot != self.last_pilot:  # control can move without this tab asking (MAVLink)
            self.last_pilot = pilot
            self._apply_pilot(pilot)
        if status.in_control != self.last_in_control:
            self.last_in_control = status.in_control
            # Let go with nobody holding it (this tab's pad lost) is no loss to another.
            taken = status.control_holder is not None
            if not status.in_control and holder == self.id and taken:
                lost = f"station {status.control_holder} flies {status.vehicle_id}"
                self.say(f"**Control lost:** {lost}; this station watches. Take control to fly.")
                self.notify("Control lost", f"{lost}; this station watches", "red")
        self._send("flown", self.flown, flown_html(status))
        self._send("status", self.status, status_html(status, pilot, holder, me=self.id))
        self._send("link", self.tabs.link.health, link_html(status))
        self._send("log", self.tabs.log, log)
        record = self.tabs.record
        self._send("recordings", record.listing, listing)
        options = ("(none)", *recordings)
        if tuple(record.pick.options) != options:
            record.pick.options = options
        if record.record is not None:
            label = "Stop recording" if self.dash.recorder.recording else "Start recording"
            if record.record.label != label:
                record.record.label = label
        sticks = status.sticks
        ui = (sticks.height_ref_m, sticks.roll_ref_rad, sticks.pitch_ref_rad)
        if ui != self.last_ui_sticks:
            self.last_ui_sticks = ui
            self._show_sticks(*ui)
        self.tabs.analyze.refresh(recordings)
        if self.replay is not None and self.replay.playing:
            record.cursor.value = round(self.replay.cursor_s(time.monotonic()), 2)

    def _show_sticks(self, height_m: float, roll_rad: float, pitch_rad: float) -> None:
        # A slider that shows what it sent agrees with the station and is left alone; any
        # other difference is the station's own change (spring-back, kill, keys, another
        # pilot) and is shown.
        pairs = (
            (self.pilot.height, height_m),
            (self.pilot.roll, math.degrees(roll_rad)),
            (self.pilot.pitch, math.degrees(pitch_rad)),
        )
        for handle, value in pairs:
            if abs(float(handle.value) - value) > 1e-6:
                handle.value = round(value, 3)
