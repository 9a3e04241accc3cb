"""The pilot's controls, declared as data: sliders (:class:`ControlSpec`), hotkeys, KILL.

Every slider range is defined here once, from the uplink's own limits, and every hotkey once
in :data:`KEY_COMMANDS`; the page's KILL button and the sticks' spring-back are JavaScript of
our own that presses those hotkeys (``app`` explains why), so their keys come from the same
table.

The spring-back script finds the stick sliders by their DOM ids, which viser sets to the
handles' ids: see :func:`dom_id`.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Callable
from dataclasses import dataclass

import viser

from quadgs.groundstation.control import HEIGHT_REF_RANGE_M, MAX_ANGLE_RAD, Sticks
from quadgs.protocol.firmwares import WireFirmware
from quadgs.protocol.uplink import DIVIDER_MAX, DIVIDER_MIN

Handler = Callable[[viser.GuiEvent], None]
#: Largest stick angle [deg] (the uplink's D limit).
STICK_DEG = math.degrees(MAX_ANGLE_RAD)
#: A keyboard nudge holds its stick this long after the last key press (or auto-repeat) [s].
KEY_HOLD_S = 0.6
#: A keyboard nudge tilts by half the stick range [rad].
KEY_ANGLE_RAD = MAX_ANGLE_RAD / 2
#: Keys 9 / 3 move the height reference by this much [m].
KEY_HEIGHT_STEP_M = 0.05


@dataclass(frozen=True)
class ControlSpec:
    """A numeric control: label (with its unit), range, step and optional slider marks."""

    label: str
    min: float
    max: float
    step: float
    marks: tuple[tuple[float, str], ...] | None = None

    def add_slider(self, gui, value: float, **options):
        """A viser slider of this range showing ``value``; ``options`` go to ``add_slider``."""
        return gui.add_slider(
            self.label,
            min=self.min,
            max=self.max,
            step=self.step,
            initial_value=value,
            marks=self.marks,
            **options,
        )

    def add_number(self, gui, value: float, **options):
        """A viser number box of this range showing ``value``."""
        return gui.add_number(
            self.label, initial_value=value, min=self.min, max=self.max, step=self.step, **options
        )


_H_LOW_M, _H_HIGH_M = HEIGHT_REF_RANGE_M
HEIGHT = ControlSpec(
    "Height [m]",
    _H_LOW_M,
    _H_HIGH_M,
    0.01,
    ((_H_LOW_M, "down"), ((_H_LOW_M + _H_HIGH_M) / 2, "0.5"), (_H_HIGH_M, "1 m")),
)
ROLL = ControlSpec(
    "Roll [deg]",
    -STICK_DEG,
    STICK_DEG,
    0.5,
    ((-STICK_DEG, "left"), (0.0, "0"), (STICK_DEG, "right")),
)
PITCH = ControlSpec(
    "Pitch [deg]",
    -STICK_DEG,
    STICK_DEG,
    0.5,
    ((-STICK_DEG, "nose down"), (0.0, "0"), (STICK_DEG, "up")),
)
#: The replay cursor; its maximum is set to the recording's length when one is loaded.
REPLAY_TIME = ControlSpec("Replay time [s]", 0.0, 1.0, 0.02)
DIVIDER = ControlSpec("Divider", DIVIDER_MIN, DIVIDER_MAX, 1)
#: Plot window choices [s].
TIME_WINDOWS_S = ("5", "10", "30", "60")


@dataclass(frozen=True)
class KeyCommand:
    """A hotkey: the key, its label in viser's command list, and what it does.

    ``action`` is one of ``kill``, ``level``, ``roll``, ``pitch`` (``amount`` = the sign of
    the nudge), ``height_step`` (``amount`` [m]) and ``floor``.
    """

    key: str
    label: str
    action: str
    amount: float = 0.0
    description: str | None = None

    def js_keydown(self) -> str:
        """JavaScript that presses this key on the page (as viser's hotkey listener hears it)."""
        event = {"key": self.key.lower(), "code": f"Key{self.key.upper()}", "bubbles": True}
        return (
            "document.documentElement.dispatchEvent("
            f"new KeyboardEvent('keydown',{json.dumps(event)}))"
        )


KILL_KEY = KeyCommand("K", "KILL", "kill", description="stop the motors now")
CENTRE_KEY = KeyCommand("H", "Level", "level", description="roll and pitch to 0")
KEY_COMMANDS: tuple[KeyCommand, ...] = (
    KILL_KEY,
    CENTRE_KEY,
    KeyCommand("5", "Level (5)", "level", description="roll and pitch to 0"),
    KeyCommand("8", "Pitch nose down", "pitch", -1.0),
    KeyCommand("2", "Pitch nose up", "pitch", 1.0),
    KeyCommand("4", "Roll left", "roll", -1.0),
    KeyCommand("6", "Roll right", "roll", 1.0),
    KeyCommand("9", "Height up", "height_step", KEY_HEIGHT_STEP_M),
    KeyCommand("3", "Height down", "height_step", -KEY_HEIGHT_STEP_M),
    KeyCommand("0", "Height to the floor", "floor"),
)

#: The KILL button's DOM id (tests and benchmarks press it by this id).
KILL_BUTTON_ID = "quadgs-kill"


def kill_html(note: str) -> str:
    """The big red KILL button: ``pointerdown`` presses the KILL hotkey (unthrottled) and
    sends KILL over the pilot socket too when its script runs (``assets/pilot.js``).

    ``window.__quadgsKill`` keeps the press time [ms] for the tests' latency figure.
    """
    press = (
        "window.__quadgsKill=Date.now();"
        "if(window.__quadgsPilotKill)window.__quadgsPilotKill();"
        f"{KILL_KEY.js_keydown()};"
    )
    return (
        '<div style="margin:4px 0 2px 0">'
        f'<button id="{KILL_BUTTON_ID}" type="button" onpointerdown="{html.escape(press)}"'
        ' style="width:100%;height:68px;border:0;border-radius:10px;background:#d7263d;'
        "color:#fff;font:800 30px/1 system-ui,sans-serif;letter-spacing:4px;cursor:pointer;"
        'box-shadow:0 3px 0 #8c1322">KILL</button>'
        '<div style="font:12px system-ui,sans-serif;color:#666;margin-top:4px">'
        f"{html.escape(note)}</div></div>"
    )


def dom_id(handle) -> str:
    """The DOM id viser gives a GUI element: its handle's id (``Slider.tsx``: ``id={uuid}``).

    viser has no public accessor for it; this is the one place that reads it.
    """
    return handle._impl.uuid


def spring_back_html(slider_ids: list[str]) -> str:
    """An invisible element whose script presses the centring hotkey when a pointer that went
    down on one of the sliders ``slider_ids`` (DOM ids) is released.

    ``add_html`` content runs no ``<script>``; an image's ``onerror`` does.
    """
    script = (
        f"window.__quadgsSpringIds={json.dumps(slider_ids)};"
        "if(!window.__quadgsSpring){window.__quadgsSpring=1;let held=false;"
        "document.addEventListener('pointerdown',e=>{held=window.__quadgsSpringIds.some(id=>{"
        "const s=document.getElementById(id);return !!(s&&s.contains(e.target));});},true);"
        "document.addEventListener('pointerup',()=>{if(held){held=false;"
        f"{CENTRE_KEY.js_keydown()};}}}},true);}}"
    )
    return f'<img alt="" src="data:," style="display:none" onerror="{html.escape(script)}">'


#: The value bubble a viser (Mantine) slider shows above its thumb while dragged covered the
#: slider above it; the number box beside every slider shows the same value.
SLIDER_LABEL_STYLE = "<style>.mantine-Slider-label{display:none}</style>"


@dataclass(frozen=True)
class PilotHandlers:
    """What the pilot block's inputs do (each a viser event callback)."""

    take: Handler
    arm: Handler
    release: Handler
    height: Handler
    roll: Handler
    pitch: Handler


@dataclass
class PilotControls:
    """The block above the tabs: KILL, take control, ARM, release, the three sticks."""

    take: viser.GuiButtonHandle
    arm: viser.GuiButtonHandle
    release: viser.GuiButtonHandle | None
    height: viser.GuiSliderHandle
    roll: viser.GuiSliderHandle
    pitch: viser.GuiSliderHandle
    message: viser.GuiMarkdownHandle

    @property
    def sticks(self) -> tuple[viser.GuiSliderHandle, ...]:
        """Height, roll and pitch sliders."""
        return (self.height, self.roll, self.pitch)


def build_pilot_controls(
    gui,
    sticks: Sticks,
    kill_note: str,
    firmware: WireFirmware,
    can_arm: bool,
    has_release: bool,
    on: PilotHandlers,
    pilot_panel: str = "",
) -> PilotControls:
    """Lay out the pilot block in ``gui`` showing ``sticks``.

    ``can_arm`` is False for firmware without ARM (its button stays, disabled, to say so);
    ``has_release`` adds the button that frees a latched stick-down KILL; ``pilot_panel`` is
    the gamepad and on-screen stick panel's HTML (:mod:`~quadgs.groundstation.pilot_panel`).
    """
    gui.add_html(kill_html(kill_note))
    if pilot_panel:
        gui.add_html(pilot_panel)
    take = gui.add_button("Take control", color="yellow", visible=False)
    take.on_click(on.take)
    arm = gui.add_button(
        "ARM (height stick down)" if can_arm else f"ARM (not on {firmware} firmware)",
        color="green",
        disabled=not can_arm,
    )
    arm.on_click(on.arm)
    release = None
    if has_release:
        release = gui.add_button("Release KILL (frees the height stick)")
        release.on_click(on.release)
    height = HEIGHT.add_slider(gui, sticks.height_ref_m)
    roll = ROLL.add_slider(gui, math.degrees(sticks.roll_ref_rad))
    pitch = PITCH.add_slider(gui, math.degrees(sticks.pitch_ref_rad))
    gui.add_html(spring_back_html([dom_id(roll), dom_id(pitch)]) + SLIDER_LABEL_STYLE)
    height.on_update(on.height)
    roll.on_update(on.roll)
    pitch.on_update(on.pitch)
    message = gui.add_markdown("")
    return PilotControls(take, arm, release, height, roll, pitch, message)
