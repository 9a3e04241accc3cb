"""The dashboard's tabs: Help, Link, Record, Log, Analyze (and Fleet) on the left, Plots right.

Each ``build_*`` function lays one tab out in the current ``client.gui`` container, wires its
buttons to the handlers it is given and returns the handles the page updates later. The
handlers themselves belong to :class:`~quadgs.groundstation.view.TabView`, which knows whether
this tab is the pilot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import viser

from quadgs.groundstation.analyze_panel import AnalysisRunner, AnalyzePanel
from quadgs.groundstation.controls import DIVIDER, REPLAY_TIME, TIME_WINDOWS_S
from quadgs.groundstation.fleet_panel import FleetTab, build_fleet_tab
from quadgs.groundstation.plots import LIVE_PLOTS, OVERLAY_PLOT, Plot
from quadgs.groundstation.recorder import FlightRecorder
from quadgs.groundstation.station import Station

Handler = Callable[[viser.GuiEvent], None]
#: Width of the Plots panel [px].
PLOTS_PANEL_PX = 520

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


def estimator_names() -> tuple[str, ...]:
    """The chapter-9 estimators ``reproduce`` offers for the replay overlay (none without it)."""
    try:
        from quadgs.reproduce.estimators import ESTIMATORS
    except ImportError:
        return ()
    return tuple(ESTIMATORS)


@dataclass
class LinkTab:
    """Link health and, on firmware that can change it, the telemetry profile and divider."""

    health: viser.GuiHtmlHandle
    profile: viser.GuiDropdownHandle | None
    divider: viser.GuiNumberHandle | None


def build_link_tab(gui, station: Station, profiles: tuple[str, ...], on_apply: Handler) -> LinkTab:
    """Link health; the profile and divider controls when ``profiles`` can be chosen from."""
    health = gui.add_html("")
    if not profiles:
        return LinkTab(health, None, None)
    profile = gui.add_dropdown("Telemetry", profiles, initial_value=profiles[0])
    divider = DIVIDER.add_number(gui, station.min_divider(True))
    gui.add_button("Apply telemetry").on_click(on_apply)
    gui.add_markdown(
        f"Smallest divider the link allows: full {station.min_divider(True)}, "
        f"basic {station.min_divider(False)}."
    )
    return LinkTab(health, profile, divider)


@dataclass(frozen=True)
class RecordHandlers:
    """What the Record tab's inputs do."""

    record: Handler
    load: Handler
    play: Handler
    seek: Handler
    live: Handler
    overlay: Handler


@dataclass
class RecordTab:
    """Recording by hand, the recordings list and the replay's controls."""

    record: viser.GuiButtonHandle | None
    listing: viser.GuiHtmlHandle
    pick: viser.GuiDropdownHandle
    play: viser.GuiButtonHandle
    cursor: viser.GuiSliderHandle
    overlay_pick: viser.GuiDropdownHandle | None


def build_record_tab(gui, recorder: FlightRecorder | None, on: RecordHandlers) -> RecordTab:
    record = None
    if recorder is not None:
        where = recorder.directory.resolve()
        every = "every flight is recorded" if recorder.auto else "record by hand"
        gui.add_markdown(f"Files go to `{where}` ({every}).")
        record = gui.add_button("Start recording", color="red")
        record.on_click(on.record)
    listing = gui.add_html("")
    pick = gui.add_dropdown("Recording", ("(none)",))
    gui.add_button("Replay this recording").on_click(on.load)
    play = gui.add_button("Play / pause", disabled=True)
    play.on_click(on.play)
    cursor = REPLAY_TIME.add_slider(gui, REPLAY_TIME.min, disabled=True)
    cursor.on_update(on.seek)
    gui.add_button("Back to live").on_click(on.live)
    names = estimator_names()
    overlay_pick = gui.add_dropdown("Overlay estimator", ("(none)", *names)) if names else None
    if overlay_pick is not None:
        overlay_pick.on_update(on.overlay)
    return RecordTab(record, listing, pick, play, cursor, overlay_pick)


@dataclass
class PlotsTab:
    """The plot window choice, live/replay line, numeric readout and the plots."""

    window: viser.GuiButtonGroupHandle
    mode: viser.GuiMarkdownHandle
    readout: viser.GuiHtmlHandle
    plots: list[Plot]
    overlay: Plot


def live_mode_text(window_s: float) -> str:
    return f"**Live** · last {window_s:g} s"


def build_plots_tab(gui, truth: bool, window_s: float, on_window: Handler) -> PlotsTab:
    window = gui.add_button_group("Window [s]", TIME_WINDOWS_S)
    window.on_click(on_window)
    gui.add_markdown(
        "3D: dark body = the vehicle's own estimate at its height"
        + (
            ", green ghost = true attitude; the view follows the true horizontal position: "
            "the floor moves under the vehicle and the green line is its last 10 s of path"
            if truth
            else ""
        )
        + ", orange ring = height reference."
    )
    mode = gui.add_markdown(live_mode_text(window_s))
    readout = gui.add_html("")
    plots = [Plot(gui, spec, truth) for spec in LIVE_PLOTS]
    overlay = Plot(gui, OVERLAY_PLOT, truth)
    plots.append(overlay)
    return PlotsTab(window, mode, readout, plots, overlay)


@dataclass(frozen=True)
class TabsLayout:
    """What the tabs show for this vehicle and what their inputs do."""

    help_text: str
    #: Telemetry profiles the pilot may ask for (none: the firmware sends one kind only).
    profiles: tuple[str, ...]
    truth: bool
    window_s: float
    on_telemetry: Handler
    on_window: Handler
    record: RecordHandlers
    #: KILL ALL's handler; None: no Fleet tab (the station sees no fleet: serial links).
    on_kill_all: Handler | None = None
    #: "Fly this vehicle" in the Fleet tab.
    on_switch: Handler | None = None


@dataclass
class Tabs:
    """Every tab's handles."""

    link: LinkTab
    record: RecordTab
    log: viser.GuiHtmlHandle
    analyze: AnalyzePanel
    plots: PlotsTab
    fleet: FleetTab | None


def build_tabs(
    gui,
    station: Station,
    recorder: FlightRecorder | None,
    analysis: AnalysisRunner,
    layout: TabsLayout,
) -> Tabs:
    """The left tab group under the controls and the right-hand Plots panel."""
    group = gui.add_tab_group()
    with group.add_tab("Help", viser.Icon.HELP):
        gui.add_markdown(layout.help_text)
    with group.add_tab("Link", viser.Icon.ANTENNA):
        link = build_link_tab(gui, station, layout.profiles, layout.on_telemetry)
    with group.add_tab("Record", viser.Icon.DEVICE_FLOPPY):
        record = build_record_tab(gui, recorder, layout.record)
    with group.add_tab("Log", viser.Icon.LIST):
        log = gui.add_html("")
    with group.add_tab("Analyze", viser.Icon.CHART_DOTS):
        analyze = AnalyzePanel(gui, analysis, recorder)
    fleet = None
    if layout.on_kill_all is not None and layout.on_switch is not None:
        with group.add_tab("Fleet", viser.Icon.DRONE):
            fleet = build_fleet_tab(gui, layout.on_kill_all, layout.on_switch)
    panel = gui.add_panel()
    with panel.add_tab("Plots", viser.Icon.CHART_LINE):
        plots = build_plots_tab(gui, layout.truth, layout.window_s, layout.on_window)
    panel.dock_right()
    panel.set_width(PLOTS_PANEL_PX)
    return Tabs(link, record, log, analyze, plots, fleet)
