"""The viser page: fly, watch, record and replay one vehicle (``shared/notes/viser.md``).

Every tab gets its own controls, plots and 3D view (``client.gui``, ``client.scene``): one tab
is the pilot (:class:`~groundstation.control.ControlArbiter`), the others watch and may take
over. One pusher thread redraws every tab at :data:`PUSH_HZ`.

KILL must survive viser's 50 ms control-panel throttle, which drops a click that another
input follows within 50 ms. The big red KILL button is therefore HTML of our own whose
``pointerdown`` presses the KILL hotkey (K), and hotkeys travel viser's unthrottled command
path; the station then re-sends KILL until telemetry shows the motors stopped. The same
trick gives the roll and pitch sliders their spring-back: releasing the pointer presses the
centring hotkey.
"""

from __future__ import annotations

import html
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser

from quadgs.errors import QuadgsError
from quadgs.groundstation.analyze_panel import AnalysisRunner, AnalyzePanel
from quadgs.groundstation.control import (
    MAX_ANGLE_RAD,
    ControlArbiter,
    describe_controller,
    kill_capability,
)
from quadgs.groundstation.recorder import FlightRecorder, RecordingInfo
from quadgs.groundstation.replay import Replay
from quadgs.groundstation.station import Station, StationStatus
from quadgs.protocol.errors import RecordingError
from quadgs.simulator.params import NOMINAL

log = logging.getLogger(__name__)

#: Plots and 3D poses are redrawn this often [Hz] (viser.md: 10-25 Hz keeps up).
PUSH_HZ = 25.0
#: Status, link and log text is refreshed this often [Hz].
TEXT_HZ = 5.0
#: Most points per plotted series; longer windows are thinned.
MAX_POINTS = 500
TIME_WINDOWS_S = ("5", "10", "30", "60")
#: A keyboard nudge holds its stick this long after the last key press (or auto-repeat).
KEY_HOLD_S = 0.6
KEY_ANGLE_RAD = MAX_ANGLE_RAD / 2
KEY_HEIGHT_STEP_M = 0.05
#: Slider input arriving this soon after a spring-back is the release's stale echo.
SPRING_ECHO_S = 0.2
KILL_HOTKEY = "K"
CENTRE_HOTKEY = "H"

HOW_TO_FLY = """\
**How to fly (one minute)**

1. The height stick must be at the bottom (0 m). Press **ARM**.
2. Raise **Height** to 0.5 m: the vehicle climbs and holds it.
3. Drag **Roll** / **Pitch** to tilt it; let go and they spring back to level.
4. **KILL** (or key **K**) stops the motors at once, from any tab.
5. To land: bring **Height** back down to 0 m.

Keys: **8 / 2** pitch, **4 / 6** roll (held while pressed), **5** level,
**9 / 3** height up / down, **0** height to the floor, **K** KILL.
Only the tab that holds control flies; others watch and may take over.
"""

HOW_TO_FLY_THESIS = """\
**How to fly the thesis firmware**

1. Wait for its calibration after power-on (about 65 s; "no telemetry yet" until then).
   It has no ARM: its motors run as soon as its program does.
2. Keep **Height** at the bottom until you want to take off, then raise it to 0.5 m.
3. Drag **Roll** / **Pitch** to tilt it; let go and they spring back to level.
4. **KILL** (or key **K**) can only command the stick-down height (h_ref = 0) and holds it
   there until **Release KILL**; to stop the motors, cut the vehicle's power.

Keys: **8 / 2** pitch, **4 / 6** roll, **5** level, **9 / 3** height, **0** floor, **K** KILL.
It sends only height and vertical speed (basic profile): the attitude plots stay empty.
"""

_KILL_HTML = """\
<div style="margin:4px 0 2px 0">
<button id="quadgs-kill" type="button"
 onpointerdown="window.__quadgsKill=Date.now();document.documentElement.dispatchEvent(
 new KeyboardEvent('keydown',{key:'k',code:'KeyK',bubbles:true}));"
 style="width:100%;height:68px;border:0;border-radius:10px;background:#d7263d;color:#fff;
 font:800 30px/1 system-ui,sans-serif;letter-spacing:4px;cursor:pointer;
 box-shadow:0 3px 0 #8c1322">KILL</button>
<div style="font:12px system-ui,sans-serif;color:#666;margin-top:4px">{note}</div>
</div>
<img alt="" src="data:," style="display:none" onerror="
if(!window.__quadgsSpring){window.__quadgsSpring=1;let held=false;
document.addEventListener('pointerdown',e=>{const r=e.target.closest&&e.target.closest(
'.mantine-Slider-root');held=!!(r&&r.querySelector('[role=slider][aria-valuemin=&quot;-10&quot;]'));},true);
document.addEventListener('pointerup',()=>{if(held){held=false;document.documentElement.dispatchEvent(
new KeyboardEvent('keydown',{key:'h',code:'KeyH',bubbles:true}));}},true);}">
"""

_COLORS = {
    "est": "#1f77b4",
    "ref": "#ff7f0e",
    "truth": "#2ca02c",
    "pwm": ("#1f77b4", "#d62728", "#2ca02c", "#9467bd"),
    "rx": "#1f77b4",
    "tx": "#d62728",
    "overlay": ("#9467bd", "#8c564b"),
}


def euler_ned_to_viser_wxyz(phi_rad: float, theta_rad: float, psi_rad: float) -> np.ndarray:
    """Attitude for viser's Z-up scene from NED/FRD Euler angles (ZYX).

    The scene's axes are north, west, up; the body's drawn axes forward, left, up. Both differ
    from NED/FRD by a half turn about x, so the body-to-world quaternion is conjugated by it:
    ``(w, x, y, z) -> (w, x, -y, -z)``.

    Parameters
    ----------
    phi_rad, theta_rad, psi_rad : float
        Roll, pitch, yaw [rad] (MODEL.md).

    Returns
    -------
    numpy.ndarray
        ``wxyz``, scalar first, unit norm.
    """
    cr, sr = math.cos(phi_rad / 2), math.sin(phi_rad / 2)
    cp, sp = math.cos(theta_rad / 2), math.sin(theta_rad / 2)
    cy, sy = math.cos(psi_rad / 2), math.sin(psi_rad / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    return np.array([w, x, -y, -z])


def estimator_names() -> tuple[str, ...]:
    """The chapter-9 estimators ``reproduce`` offers for the replay overlay (none without it)."""
    try:
        from quadgs.reproduce.estimators import ESTIMATORS
    except ImportError:
        return ()
    return tuple(ESTIMATORS)


def overlay(name: str, replay: Replay) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch [rad] of estimator ``name`` run over the replayed recording."""
    from quadgs.reproduce.estimators import run_estimator

    phi, theta, _ = run_estimator(name, replay.recording)
    return np.asarray(phi, dtype=float), np.asarray(theta, dtype=float)


def _thin(n: int) -> slice:
    step = max(1, math.ceil(n / MAX_POINTS))
    return slice((n - 1) % step, n, step)


def _finite_or(value: float, default: float) -> float:
    return value if math.isfinite(value) else default


def _fill_gaps(values: np.ndarray) -> np.ndarray:
    """NaN -> the previous finite value (0 before any): uPlot's autoscale dislikes NaN."""
    out = np.asarray(values, dtype=float).copy()
    bad = ~np.isfinite(out)
    if not bad.any():
        return out
    idx = np.where(~bad, np.arange(len(out)), 0)
    np.maximum.accumulate(idx, out=idx)
    out = out[idx]
    out[~np.isfinite(out)] = 0.0
    return out


def _badge(text: str, colour: str) -> str:
    return (
        f'<span style="display:inline-block;margin:2px 4px 2px 0;padding:3px 9px;'
        f"border-radius:12px;background:{colour};color:#fff;"
        f'font:600 13px system-ui,sans-serif">{html.escape(text)}</span>'
    )


def status_html(status: StationStatus, pilot: bool, holder: str | None) -> str:
    """The state-at-a-glance block: link, armed, failsafe, landing cut, firmware, control."""
    green, red, grey, amber, blue = "#2a9d3f", "#d7263d", "#8a8f98", "#e08e0b", "#3066be"
    link_colour = green if status.link_state == "UP" else red
    badges = [_badge(f"link {status.link_state.lower()}", link_colour)]
    if status.armed is None:
        badges.append(_badge("armed ?", grey))
    else:
        badges.append(
            _badge("ARMED" if status.armed else "disarmed", red if status.armed else grey)
        )
    if status.failsafe:
        badges.append(_badge("FAILSAFE", amber))
    if status.landing_cut:
        badges.append(_badge("landing cut", amber))
    if status.kill_latched:
        badges.append(_badge("KILL latched", red))
    badges.append(_badge(f"firmware {status.firmware}", blue))
    if pilot:
        badges.append(_badge("you fly", green))
    else:
        badges.append(_badge(f"watching: {holder} flies" if holder else "nobody flies", grey))
    age = status.last_line_age_s
    age_text = "no telemetry yet" if age is None else f"last line {age * 1e3:.0f} ms ago"
    if status.kill_pending:
        kill_text = " · KILL re-sending until the motors stop"
    elif status.kill_confirmed:
        kill_text = " · motors stopped"
    else:
        kill_text = ""
    return (
        f'<div>{"".join(badges)}</div><div style="font:12px system-ui,sans-serif;color:#555">'
        f"{html.escape(age_text)}{html.escape(kill_text)}</div>"
    )


def link_html(status: StationStatus) -> str:
    """Link health: bytes per second, baud use, time since the last line, rejected lines."""
    rows = [
        ("received", f"{status.rx_Bps:.0f} B/s"),
        ("sent", f"{status.tx_Bps:.0f} B/s"),
        (
            "baud use",
            "no serial limit"
            if status.baud_use is None
            else f"{status.baud_use:.0%} of {status.baud} baud",
        ),
        (
            "last good line",
            "never" if status.last_line_age_s is None else f"{status.last_line_age_s:.2f} s ago",
        ),
        ("telemetry lines", f"{status.lines}"),
        ("could not send", f"{status.unsent_bytes} B"),
        ("profile", status.profile or "unknown"),
    ]
    rejected = {k: v for k, v in status.rejected.items() if v}
    rows.append(
        ("rejected", ", ".join(f"{k} {v}" for k, v in rejected.items()) if rejected else "none")
    )
    cells = "".join(
        f'<tr><td style="color:#666;padding:1px 8px 1px 0">{html.escape(k)}</td>'
        f"<td>{html.escape(v)}</td></tr>"
        for k, v in rows
    )
    return f'<table style="font:13px system-ui,sans-serif">{cells}</table>'


def readout_html(latest: dict[str, float], wall_offset_s: float | None) -> str:
    """The newest row in numbers, above the plots.

    ``data-rx`` carries the row's receive time as wall-clock seconds (live only), so a page
    script can tell how old what it shows is.
    """
    z = latest.get("z", math.nan)
    if not math.isfinite(z):
        return '<div id="quadgs-readout" style="font:13px system-ui">no telemetry yet</div>'

    def num(name: str, fmt: str, scale: float = 1.0) -> str:
        value = latest.get(name, math.nan)
        return "–" if not math.isfinite(value) else format(value * scale, fmt)

    deg = 180 / math.pi
    rx = latest.get("rx_s", math.nan)
    rx_attr = (
        f' data-rx="{rx + wall_offset_s:.4f}"'
        if wall_offset_s is not None and math.isfinite(rx)
        else ""
    )
    pwm = " ".join(num(f"pwm{i}", ".0f") for i in range(1, 5))
    return (
        f'<div id="quadgs-readout"{rx_attr} style="font:13px ui-monospace,monospace">'
        f'height <b id="quadgs-z">{num("z", ".2f")}</b> m (ref {num("z_ref", ".2f")}) · '
        f"climb {num('w', '+.2f', -1.0)} m/s · roll {num('phi', '+.1f', deg)}° · "
        f"pitch {num('theta', '+.1f', deg)}°<br>PWM {pwm} us · armed {num('armed', '.0f')}</div>"
    )


def recordings_html(items: list[RecordingInfo]) -> str:
    """The recordings list, newest first, with lengths (and why a file cannot be read)."""
    if not items:
        return '<div style="font:13px system-ui;color:#666">No recordings yet.</div>'

    def length(i: RecordingInfo) -> str:
        if i.problem is not None:
            return html.escape(i.problem)
        return "?" if math.isnan(i.length_s) else f"{i.length_s:.1f} s"

    rows = "".join(
        f"<tr><td>{html.escape(i.path.name)}{' (recording)' if i.active else ''}</td>"
        f'<td style="text-align:right;padding-left:8px">{length(i)}</td></tr>'
        for i in items[:20]
    )
    return f'<table style="font:13px system-ui,sans-serif">{rows}</table>'


@dataclass
class _KeyHold:
    """A keyboard nudge: the stick value and when it springs back [s]."""

    value_rad: float = 0.0
    until_s: float = 0.0


class _Plot:
    """One uPlot chart and how to fill it from a window of columns."""

    def __init__(
        self,
        gui,
        title: str,
        series: list[tuple[str, str, Callable[[dict[str, np.ndarray]], np.ndarray]]],
        y_label: str,
        visible: bool = True,
    ) -> None:
        self.getters = [get for _, _, get in series]
        empty = tuple(np.zeros(2) for _ in range(len(series) + 1))
        self.handle = gui.add_uplot(
            data=empty,
            series=(
                {"label": "t [s]"},
                *({"label": label, "stroke": colour, "width": 1.5} for label, colour, _ in series),
            ),
            title=title,
            scales={"x": {"time": False}},
            axes=({"label": "t [s]"}, {"label": y_label, "size": 52}),
            legend={"show": True, "live": False},
            cursor={"show": False},
            aspect=2.8,
            visible=visible,
        )

    def push(self, x: np.ndarray, columns: dict[str, np.ndarray]) -> None:
        if len(x) < 2 or not self.handle.visible:
            return
        sl = _thin(len(x))
        raw = [get(columns)[sl] for get in self.getters]
        if not any(np.isfinite(y).any() for y in raw):
            return  # nothing to show (a basic-profile link has no attitude): no fake zeros
        ys = tuple(_fill_gaps(y) for y in raw)
        self.handle.data = (np.asarray(x[sl], dtype=float), *ys)


def _col(name: str, scale: float = 1.0) -> Callable[[dict[str, np.ndarray]], np.ndarray]:
    def get(columns: dict[str, np.ndarray]) -> np.ndarray:
        values = columns.get(name)
        if values is None:
            length = len(next(iter(columns.values()))) if columns else 0
            return np.full(length, np.nan)
        return values * scale

    return get


class _TabView:
    """Everything one browser tab shows, and its input handlers."""

    def __init__(self, dash: Dashboard, client: viser.ClientHandle) -> None:
        self.dash = dash
        self.client = client
        self.id = client.client_id
        self.replay: Replay | None = None
        self.closed = False
        self.window_s = 10.0
        self.spring_echo_until_s = 0.0
        self.last_status = ""
        self.last_link = ""
        self.last_log = ""
        self.last_recordings = ""
        self.last_ui_sticks = None
        self.last_pilot = dash.arbiter.may_fly(self.id)
        self.keys = {"roll": _KeyHold(), "pitch": _KeyHold()}
        self._build()

    # -- layout ----------------------------------------------------------------------------

    def _build(self) -> None:
        dash, gui = self.dash, self.client.gui
        station = dash.station
        gui.configure_theme(
            show_share_button=False,
            control_width="large",
            brand_color=(48, 102, 190),
            titlebar_content=None,
        )
        gui.set_panel_label(f"quadgs · {dash.vehicle_label}")
        gui.main_panel.dock_left()
        self.status = gui.add_html("")
        thesis = station.config.firmware == "thesis"
        note = kill_capability(station.config.firmware) + " Key: K."
        self.kill_html = gui.add_html(_KILL_HTML.replace("{note}", html.escape(note)))
        self.take = gui.add_button("Take control", color="yellow", visible=False)
        self.take.on_click(self._on_take)
        self.arm = gui.add_button(
            "ARM (height stick down)" if not thesis else "ARM (not on thesis firmware)",
            color="green",
            disabled=thesis,
        )
        self.arm.on_click(self._on_arm)
        if thesis:
            self.release = gui.add_button("Release KILL (frees the height stick)")
            self.release.on_click(self._on_release)
        sticks = station.sticks
        self.height = gui.add_slider(
            "Height [m]",
            min=0.0,
            max=1.0,
            step=0.01,
            initial_value=sticks.height_ref_m,
            marks=((0.0, "down"), (0.5, "0.5"), (1.0, "1 m")),
        )
        self.roll = gui.add_slider(
            "Roll [deg]",
            min=-10.0,
            max=10.0,
            step=0.5,
            initial_value=math.degrees(sticks.roll_ref_rad),
            marks=((-10.0, "left"), (0.0, "0"), (10.0, "right")),
        )
        self.pitch = gui.add_slider(
            "Pitch [deg]",
            min=-10.0,
            max=10.0,
            step=0.5,
            initial_value=math.degrees(sticks.pitch_ref_rad),
            marks=((-10.0, "nose down"), (0.0, "0"), (10.0, "up")),
        )
        self.height.on_update(self._on_height)
        self.roll.on_update(self._on_roll)
        self.pitch.on_update(self._on_pitch)
        self.message = gui.add_markdown("")

        tabs = gui.add_tab_group()
        with tabs.add_tab("Help", viser.Icon.HELP):
            gui.add_markdown(HOW_TO_FLY_THESIS if thesis else HOW_TO_FLY)
        with tabs.add_tab("Link", viser.Icon.ANTENNA):
            self.link = gui.add_html("")
            if station.config.firmware == "v2":
                self.profile = gui.add_dropdown(
                    "Telemetry", ("full", "basic"), initial_value="full"
                )
                self.divider = gui.add_number(
                    "Divider", initial_value=station.min_divider(True), min=1, max=50, step=1
                )
                apply = gui.add_button("Apply telemetry")
                apply.on_click(self._on_telemetry)
                gui.add_markdown(
                    f"Smallest divider the link allows: full {station.min_divider(True)}, "
                    f"basic {station.min_divider(False)}."
                )
        with tabs.add_tab("Record", viser.Icon.DEVICE_FLOPPY):
            if dash.recorder is None:
                self.record = None
            else:
                where = dash.recorder.directory.resolve()
                every = "every flight is recorded" if dash.recorder.auto else "record by hand"
                gui.add_markdown(f"Files go to `{where}` ({every}).")
                self.record = gui.add_button("Start recording", color="red")
                self.record.on_click(self._on_record)
            self.recordings = gui.add_html("")
            self.replay_pick = gui.add_dropdown("Recording", ("(none)",))
            load = gui.add_button("Replay this recording")
            load.on_click(self._on_load)
            self.play = gui.add_button("Play / pause", disabled=True)
            self.play.on_click(self._on_play)
            self.cursor = gui.add_slider(
                "Replay time [s]", min=0.0, max=1.0, step=0.02, initial_value=0.0, disabled=True
            )
            self.cursor.on_update(self._on_seek)
            live = gui.add_button("Back to live")
            live.on_click(self._on_live)
            names = estimator_names()
            self.overlay_pick = (
                gui.add_dropdown("Overlay estimator", ("(none)", *names)) if names else None
            )
            if self.overlay_pick is not None:
                self.overlay_pick.on_update(self._on_overlay)
        with tabs.add_tab("Log", viser.Icon.LIST):
            self.log = gui.add_html("")
        with tabs.add_tab("Analyze", viser.Icon.CHART_DOTS):
            self.analyze = AnalyzePanel(gui, dash.analysis, dash.recorder)

        panel = gui.add_panel()
        with panel.add_tab("Plots", viser.Icon.CHART_LINE):
            self.window = gui.add_button_group("Window [s]", TIME_WINDOWS_S)
            self.window.on_click(self._on_window)
            gui.add_markdown(
                "3D: dark body = the vehicle's own estimate at its height"
                + (", green ghost = true attitude" if dash.truth else "")
                + ", orange ring = height reference."
            )
            self.mode = gui.add_markdown(f"**Live** · last {self.window_s:g} s")
            self.readout = gui.add_html("")
            self.last_readout = ""
            truth = dash.truth
            self.plots = [
                _Plot(
                    gui,
                    "Roll",
                    [
                        ("estimate", _COLORS["est"], _col("phi", 180 / math.pi)),
                        ("setpoint", _COLORS["ref"], _col("phi_ref", 180 / math.pi)),
                        *(
                            [("truth", _COLORS["truth"], _col("true_phi", 180 / math.pi))]
                            if truth
                            else []
                        ),
                    ],
                    "deg",
                ),
                _Plot(
                    gui,
                    "Pitch",
                    [
                        ("estimate", _COLORS["est"], _col("theta", 180 / math.pi)),
                        ("setpoint", _COLORS["ref"], _col("theta_ref", 180 / math.pi)),
                        *(
                            [("truth", _COLORS["truth"], _col("true_theta", 180 / math.pi))]
                            if truth
                            else []
                        ),
                    ],
                    "deg",
                ),
                _Plot(
                    gui,
                    "Height",
                    [
                        ("z", _COLORS["est"], _col("z")),
                        ("reference", _COLORS["ref"], _col("z_ref")),
                        *([("truth", _COLORS["truth"], _col("true_h"))] if truth else []),
                    ],
                    "m",
                ),
                _Plot(
                    gui,
                    "Climb rate (-w)",
                    [
                        ("estimate", _COLORS["est"], _col("w", -1.0)),
                        *([("truth", _COLORS["truth"], _col("true_w", -1.0))] if truth else []),
                    ],
                    "m/s",
                ),
                _Plot(
                    gui,
                    "Motors",
                    [(f"pwm{i}", c, _col(f"pwm{i}")) for i, c in enumerate(_COLORS["pwm"], 1)],
                    "us",
                ),
                _Plot(
                    gui,
                    "Link",
                    [
                        ("received", _COLORS["rx"], _col("link_rx_Bps")),
                        ("sent", _COLORS["tx"], _col("link_tx_Bps")),
                    ],
                    "B/s",
                ),
            ]
            deg = 180 / math.pi
            self.overlay_plot = _Plot(
                gui,
                "Estimator overlay (replay)",
                [
                    ("firmware roll", _COLORS["est"], _col("phi", deg)),
                    ("overlay roll", _COLORS["overlay"][0], _col("overlay_phi", deg)),
                    ("firmware pitch", _COLORS["ref"], _col("theta", deg)),
                    ("overlay pitch", _COLORS["overlay"][1], _col("overlay_theta", deg)),
                ],
                "deg",
                visible=False,
            )
            self.plots.append(self.overlay_plot)
        panel.dock_right()
        panel.set_width(520)
        self._build_scene()
        self._apply_pilot(dash.arbiter.may_fly(self.id))

    def _build_scene(self) -> None:
        scene = self.client.scene
        scene.configure_environment_map(hdri=None)
        scene.configure_default_lights(cast_shadow=False)
        scene.add_grid("/floor", width=4.0, height=4.0, cell_size=0.25, shadow_opacity=0.0)
        self.body = self._add_vehicle("/vehicle", opacity=None, colour=(60, 64, 72))
        self.ghost = (
            self._add_vehicle("/truth", opacity=0.35, colour=(44, 160, 44))
            if self.dash.truth
            else None
        )
        # The height reference: an orange ring at h_ref around the vehicle.
        angle = np.linspace(0.0, 2 * math.pi, 49)
        ring = np.stack([0.42 * np.cos(angle), 0.42 * np.sin(angle), np.zeros_like(angle)], 1)
        self.href = scene.add_line_segments(
            "/href",
            points=np.stack([ring[:-1], ring[1:]], 1),
            colors=(255, 127, 14),
            line_width=3.0,
        )
        self.pole = scene.add_line_segments(
            "/pole",
            points=np.zeros((1, 2, 3)),
            colors=(120, 120, 120),
            line_width=2.0,
        )

    def _add_vehicle(self, name: str, opacity: float | None, colour: tuple[int, int, int]):
        scene = self.client.scene
        arm_m = NOMINAL.body.arm_m
        frame = scene.add_frame(name, show_axes=False)
        for i, (dx, dy) in enumerate(((1, 0), (0, 1), (-1, 0), (0, -1))):
            # M1 front (+x), M2 left (+y in the drawn frame), M3 back, M4 right.
            front = i == 0
            scene.add_box(
                f"{name}/arm{i + 1}",
                dimensions=(arm_m, 0.025, 0.02) if dx else (0.025, arm_m, 0.02),
                position=(dx * arm_m / 2, dy * arm_m / 2, 0.0),
                color=(215, 38, 61) if front else colour,
                opacity=opacity,
                cast_shadow=False,
                receive_shadow=False,
            )
            scene.add_cylinder(
                f"{name}/rotor{i + 1}",
                radius=NOMINAL.rotor.radius_m,
                height=0.006,
                position=(dx * arm_m, dy * arm_m, 0.03),
                color=(120, 170, 230) if opacity is None else colour,
                opacity=0.55 if opacity is None else opacity,
                cast_shadow=False,
                receive_shadow=False,
            )
        scene.add_box(
            f"{name}/hub",
            dimensions=(0.12, 0.12, 0.05),
            color=colour,
            opacity=opacity,
            cast_shadow=False,
            receive_shadow=False,
        )
        return frame

    # -- pilot or watcher -----------------------------------------------------------------

    def _apply_pilot(self, pilot: bool) -> None:
        self.take.visible = not pilot
        for handle in (self.height, self.roll, self.pitch):
            handle.disabled = not pilot
        if self.dash.station.config.firmware == "v2":
            self.arm.disabled = not pilot

    def notify(self, title: str, body: str, colour: str = "blue") -> None:
        self.client.add_notification(title, body, auto_close_seconds=6.0, color=colour)

    def say(self, text: str) -> None:
        self.message.content = text

    # -- input -----------------------------------------------------------------------------

    def _pilot(self) -> bool:
        return self.dash.arbiter.may_fly(self.id)

    def _on_take(self, event: viser.GuiEvent) -> None:
        self.dash.take_over(self)

    def _on_arm(self, event: viser.GuiEvent) -> None:
        if not self._pilot():
            self.say("Only the tab that holds control can ARM: take control first.")
            return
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
        return event.client is not None and self._pilot()

    def _on_height(self, event: viser.GuiEvent) -> None:
        if self._stick_input(event):
            self.dash.station.set_sticks(height_ref_m=float(self.height.value))

    def _on_roll(self, event: viser.GuiEvent) -> None:
        if self._stick_input(event) and time.monotonic() >= self.spring_echo_until_s:
            self.dash.station.set_sticks(roll_ref_rad=math.radians(float(self.roll.value)))

    def _on_pitch(self, event: viser.GuiEvent) -> None:
        if self._stick_input(event) and time.monotonic() >= self.spring_echo_until_s:
            self.dash.station.set_sticks(pitch_ref_rad=math.radians(float(self.pitch.value)))

    def centre(self) -> None:
        """Spring back: roll and pitch to level (pointer released, or key 5 / H)."""
        self.spring_echo_until_s = time.monotonic() + SPRING_ECHO_S
        for hold in self.keys.values():
            hold.until_s = 0.0
        self.dash.station.set_sticks(roll_ref_rad=0.0, pitch_ref_rad=0.0)

    def key_nudge(self, axis: str, sign: float) -> None:
        hold = self.keys[axis]
        hold.value_rad = sign * KEY_ANGLE_RAD
        hold.until_s = time.monotonic() + KEY_HOLD_S
        if axis == "roll":
            self.dash.station.set_sticks(roll_ref_rad=hold.value_rad)
        else:
            self.dash.station.set_sticks(pitch_ref_rad=hold.value_rad)

    def expire_keys(self, now_s: float) -> None:
        for axis, hold in self.keys.items():
            if hold.until_s and now_s >= hold.until_s:
                hold.until_s = 0.0
                if axis == "roll":
                    self.dash.station.set_sticks(roll_ref_rad=0.0)
                else:
                    self.dash.station.set_sticks(pitch_ref_rad=0.0)

    def _on_telemetry(self, event: viser.GuiEvent) -> None:
        if not self._pilot():
            self.say("Only the tab that holds control can change the telemetry: take control.")
            return
        decision = self.dash.station.request_telemetry(
            self.profile.value == "full", int(self.divider.value)
        )
        self.say(decision.reason if decision.accepted else f"**Refused:** {decision.reason}.")

    def _on_record(self, event: viser.GuiEvent) -> None:
        recorder = self.dash.recorder
        if recorder is None or self.record is None:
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
        self.window_s = float(self.window.value)
        if self.replay is None:
            self.mode.content = f"**Live** · last {self.window_s:g} s"

    def _on_load(self, event: viser.GuiEvent) -> None:
        recorder = self.dash.recorder
        name = self.replay_pick.value
        if recorder is None or name == "(none)":
            self.say("No recording chosen.")
            return
        try:
            replay = Replay.open(str(recorder.directory / name))
        except (RecordingError, OSError) as error:
            self.say(f"**Cannot replay:** {error}")
            return
        self.replay = replay
        self.cursor.max = max(replay.duration_s, 0.02)
        self.cursor.value = 0.0
        self.cursor.disabled = False
        self.play.disabled = False
        replay.play(time.monotonic())
        self.mode.content = f"**Replay** of `{name}` ({replay.duration_s:.1f} s)"
        self._apply_overlay()

    def _on_overlay(self, event: viser.GuiEvent) -> None:
        if event.client is not None:
            self._apply_overlay()

    def _apply_overlay(self) -> None:
        """Run the chosen chapter-9 estimator over the replayed recording and plot it."""
        name = "(none)" if self.overlay_pick is None else self.overlay_pick.value
        if self.replay is None or name == "(none)":
            self.overlay_plot.handle.visible = False
            return
        try:
            phi, theta = overlay(name, self.replay)
        except QuadgsError as error:
            self.say(f"**No overlay:** {error}")
            self.overlay_plot.handle.visible = False
            return
        self.replay.data["overlay_phi"] = phi
        self.replay.data["overlay_theta"] = theta
        self.overlay_plot.handle.visible = True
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
            self.replay.seek(float(self.cursor.value), time.monotonic())

    def _on_live(self, event: viser.GuiEvent) -> None:
        self.replay = None
        self.overlay_plot.handle.visible = False
        self.cursor.disabled = True
        self.play.disabled = True
        self.mode.content = f"**Live** · last {self.window_s:g} s"

    # -- drawing ---------------------------------------------------------------------------

    def push(self, now_s: float) -> None:
        """Redraw plots and the 3D view from the live station or the replay."""
        if self.replay is None:
            x, columns = self.dash.live_window(self.window_s, now_s)
            latest = {name: values[-1] for name, values in columns.items() if len(values)}
        else:
            x, columns = self.replay.window(self.window_s, now_s)
            latest = self.replay.at(now_s)
        for plot in self.plots:
            plot.push(x, columns)
        self._pose(latest)
        text = readout_html(latest, self.dash.wall_offset_s if self.replay is None else None)
        if text != self.last_readout:
            self.readout.content = text
            self.last_readout = text

    def _pose(self, latest: dict[str, float]) -> None:
        phi = _finite_or(latest.get("phi", math.nan), 0.0)
        theta = _finite_or(latest.get("theta", math.nan), 0.0)
        psi = _finite_or(latest.get("psi", math.nan), 0.0)
        z = _finite_or(latest.get("z", math.nan), 0.0)
        self.body.wxyz = euler_ned_to_viser_wxyz(phi, theta, psi)
        self.body.position = (0.0, 0.0, z)
        self.pole.points = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, z]]])
        z_ref = latest.get("z_ref", math.nan)
        self.href.visible = math.isfinite(z_ref)
        if math.isfinite(z_ref):
            self.href.position = (0.0, 0.0, z_ref)
        if self.ghost is not None:
            t_phi = latest.get("true_phi", math.nan)
            self.ghost.visible = math.isfinite(t_phi)
            if math.isfinite(t_phi):
                self.ghost.wxyz = euler_ned_to_viser_wxyz(
                    t_phi,
                    _finite_or(latest.get("true_theta", math.nan), 0.0),
                    _finite_or(latest.get("true_psi", math.nan), 0.0),
                )
                self.ghost.position = (0.0, 0.0, _finite_or(latest.get("true_h", math.nan), z))

    def refresh_text(
        self, status: StationStatus, log: str, listing: str, recordings: list[str]
    ) -> None:
        """Status badges, link table, log and recordings list; sent only when changed."""
        holder = self.dash.arbiter.holder
        pilot = holder == self.id
        if pilot != self.last_pilot:  # control can move without this tab asking (MAVLink)
            self.last_pilot = pilot
            self._apply_pilot(pilot)
        label = None if holder is None else describe_controller(holder)
        text = status_html(status, pilot, label)
        if text != self.last_status:
            self.status.content = text
            self.last_status = text
        link = link_html(status)
        if link != self.last_link:
            self.link.content = link
            self.last_link = link
        if log != self.last_log:
            self.log.content = log
            self.last_log = log
        if listing != self.last_recordings:
            self.last_recordings = listing
            self.recordings.content = listing
        options = ("(none)", *recordings)
        if tuple(self.replay_pick.options) != options:
            self.replay_pick.options = options
        if self.record is not None:
            label = "Stop recording" if self.dash.recorder.recording else "Start recording"
            if self.record.label != label:
                self.record.label = label
        sticks = status.sticks
        ui = (sticks.height_ref_m, sticks.roll_ref_rad, sticks.pitch_ref_rad)
        if ui != self.last_ui_sticks:
            self.last_ui_sticks = ui
            self._show_sticks(*ui)
        self.analyze.refresh(recordings)
        if self.replay is not None and self.replay.playing:
            self.cursor.value = round(self.replay.cursor_s(time.monotonic()), 2)

    def _show_sticks(self, height_m: float, roll_rad: float, pitch_rad: float) -> None:
        # A slider that shows what it sent agrees with the station and is left alone; any
        # other difference is the station's own change (spring-back, kill, keys, another
        # pilot) and is shown.
        pairs = (
            (self.height, height_m),
            (self.roll, math.degrees(roll_rad)),
            (self.pitch, math.degrees(pitch_rad)),
        )
        for handle, value in pairs:
            if abs(float(handle.value) - value) > 1e-6:
                handle.value = round(value, 3)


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
        #: Wall clock minus the station's monotonic clock [s], for ``data-rx``.
        self.wall_offset_s = time.time() - station.clock()
        self._views: dict[int, _TabView] = {}
        self._views_lock = threading.Lock()
        self._stop = threading.Event()
        self._link_log: deque[tuple[float, float, float]] = deque(maxlen=int(60 * TEXT_HZ) + 1)
        self._push_times: deque[float] = deque(maxlen=200)
        self._push_errors = 0
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        if self.server.get_port() != port:
            taken = self.server.get_port()
            self.server.stop()
            raise PortInUseError(
                f"port {port} on {host} is in use (viser would have taken {taken})"
            )
        self.port = port
        self.host = host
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

    @property
    def url(self) -> str:
        """The page's address."""
        return f"http://{self.host}:{self.port}"

    def _commands(self) -> None:
        gui = self.server.gui
        kill = gui.add_command("KILL", description="stop the motors now", hotkey=KILL_HOTKEY)

        @kill.on_trigger
        def _kill(event) -> None:
            # Any tab may KILL, pilot or not.
            self.station.kill()
            self.station.log(f"KILL from tab {event.client_id}")

        centre = gui.add_command("Level", description="roll and pitch to 0", hotkey=CENTRE_HOTKEY)
        centre.on_trigger(lambda event: self._for_pilot(event, lambda v: v.centre()))
        level5 = gui.add_command("Level (5)", description="roll and pitch to 0", hotkey="5")
        level5.on_trigger(lambda event: self._for_pilot(event, lambda v: v.centre()))
        nudges = (
            ("8", "Pitch nose down", "pitch", -1.0),
            ("2", "Pitch nose up", "pitch", 1.0),
            ("4", "Roll left", "roll", -1.0),
            ("6", "Roll right", "roll", 1.0),
        )
        for key, label, axis, sign in nudges:
            command = gui.add_command(label, hotkey=key)
            command.on_trigger(
                lambda event, a=axis, s=sign: self._for_pilot(event, lambda v: v.key_nudge(a, s))
            )
        heights = (("9", "Height up", KEY_HEIGHT_STEP_M), ("3", "Height down", -KEY_HEIGHT_STEP_M))
        for key, label, step in heights:
            command = gui.add_command(label, hotkey=key)
            command.on_trigger(
                lambda event, d=step: self._for_pilot(event, lambda v: self._bump(d))
            )
        floor = gui.add_command("Height to the floor", hotkey="0")
        floor.on_trigger(
            lambda event: self._for_pilot(
                event, lambda v: self.station.set_sticks(height_ref_m=0.0)
            )
        )

    def _bump(self, step_m: float) -> None:
        self.station.set_sticks(height_ref_m=self.station.sticks.height_ref_m + step_m)

    def _for_pilot(self, event, action: Callable[[_TabView], None]) -> None:
        with self._views_lock:
            view = self._views.get(event.client_id)
        if view is not None and self.arbiter.may_fly(view.id):
            action(view)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        with self._views_lock:
            pilot = self.arbiter.join(client.client_id)
        view = _TabView(self, client)
        with self._views_lock:
            self._views[client.client_id] = view
        if pilot:
            self.station.pilot_present(True)
            self.station.log(f"tab {client.client_id} holds control")

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._views_lock:
            view = self._views.pop(client.client_id, None)
            lost = self.arbiter.leave(client.client_id)
        if view is not None:
            view.closed = True
        if lost:
            self.station.pilot_present(False)
            self.station.log(
                f"the pilot's tab {client.client_id} closed: roll and pitch centred, height held"
                + (
                    "; the vehicle's failsafe lands it"
                    if self.station.config.firmware == "v2"
                    else ""
                )
            )

    def take_over(self, view: _TabView) -> None:
        """``view``'s tab becomes the pilot; the previous pilot's tab is told."""
        with self._views_lock:
            previous = self.arbiter.take_over(view.id)
            old = self._views.get(previous) if previous is not None else None
        self.station.pilot_present(True)
        self.station.log(f"tab {view.id} took control")
        view._apply_pilot(True)
        view.say("")
        if old is not None:
            old._apply_pilot(False)
            old.notify("Control taken", f"tab {view.id} took control; this tab now watches")

    def live_window(self, seconds: float, now_s: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The live telemetry of the last ``seconds``, x in seconds relative to now."""
        columns = self.station.window(seconds)
        x = columns["rx_s"] - now_s
        if self._link_log and len(x):
            link = np.array(self._link_log)
            columns["link_rx_Bps"] = np.interp(columns["rx_s"], link[:, 0], link[:, 1])
            columns["link_tx_Bps"] = np.interp(columns["rx_s"], link[:, 0], link[:, 2])
        return x, columns

    def _push_loop(self) -> None:
        period = 1.0 / PUSH_HZ
        next_push = time.monotonic()
        next_text = next_push
        while not self._stop.is_set():
            now = time.monotonic()
            if now < next_push:
                self._stop.wait(next_push - now)
                continue
            next_push = max(next_push + period, now)
            with self._views_lock:
                views = list(self._views.values())
            try:
                for view in views:
                    if view.closed:
                        continue
                    if self.arbiter.may_fly(view.id):
                        view.expire_keys(now)
                    view.push(now)
                if now >= next_text:
                    next_text = now + 1.0 / TEXT_HZ
                    self._refresh_text(views, now)
                self.server.flush()
            except Exception:  # the page must keep drawing whatever one frame did
                self._push_errors += 1
                if self._push_errors == 1:
                    log.exception("dashboard: drawing failed (logged once; drawing goes on)")
            self._push_times.append(now)

    def _refresh_text(self, views: list[_TabView], now: float) -> None:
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
        for view in views:
            if not view.closed:
                view.refresh_text(status, log, listing, names)

    def close(self) -> None:
        """Stop the pusher and the web server (the station is the caller's to close)."""
        self._stop.set()
        self._pusher.join(timeout=2.0)
        self.analysis.close()
        self.server.stop()


class PortInUseError(QuadgsError, OSError):
    """The dashboard's port is taken."""
