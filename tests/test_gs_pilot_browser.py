"""Flying with a gamepad and the on-screen stick, in real headless chromium, against the real
``quadgs`` and its simulated vehicle, judged by the vehicle's own telemetry and truth.

The gamepad is a script that stands in for ``navigator.getGamepads`` (Playwright's
``add_init_script``): the page's pilot script reads it exactly as it reads a real pad.
The tests run in file order on one vehicle.
"""

from __future__ import annotations

import math
import shutil
import time

import pytest

from tests.gs_support import (
    CHROMIUM,
    KILL_DEADLINE_S,
    PAGE_WAIT_MS,
    kill_from_page,
    motors_stopped,
    press,
    set_height,
    start_dashboard,
)

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason="needs Debian's chromium"),
]
playwright_api = pytest.importorskip("playwright.sync_api")

PAD_ID = "Test Pad (STANDARD GAMEPAD Vendor: 0000 Product: 0000)"
#: A standard-mapping pad the test moves through ``window.__testPad``.
FAKE_PAD = """
(() => {
  const buttons = Array.from({length: 17}, () => ({pressed: false, touched: false, value: 0}));
  window.__testPad = {id: PAD_ID, index: 0, connected: true, mapping: 'standard',
                      axes: [0, 0, 0, 0], buttons, timestamp: 0};
  window.__testPads = [window.__testPad];
  Object.defineProperty(Navigator.prototype, 'getGamepads',
                        {configurable: true, value: () => window.__testPads});
})();
""".replace("PAD_ID", repr(PAD_ID))
DEG = math.pi / 180


def pad(page, axes=None, button=None, pressed=False, connected=True) -> None:
    """Move the test pad: set some axes, press or release one button, (dis)connect it."""
    page.evaluate(
        """([axes, button, pressed, connected]) => {
            const p = window.__testPad;
            if (axes) axes.forEach((v, i) => { if (v !== null) p.axes[i] = v; });
            if (button !== null) p.buttons[button] = {pressed, touched: pressed,
                                                      value: pressed ? 1 : 0};
            p.timestamp += 1;
            window.__testPads = connected ? [p] : [];
        }""",
        [axes, button, pressed, connected],
    )


def pilot_online(page) -> None:
    """Wait until the page's pilot script has its websocket open."""
    page.wait_for_function("() => window.__quadgsPilotState?.online", timeout=PAGE_WAIT_MS)


def fly_here(page) -> None:
    """Make this tab the pilot: a reloaded tab can join before its old self has left."""
    flying = page.get_by_text("you fly")
    take = page.get_by_role("button", name="Take control", exact=True)
    flying.or_(take).first.wait_for(timeout=PAGE_WAIT_MS)
    if not flying.is_visible():
        take.dispatch_event("click")
        flying.wait_for(timeout=PAGE_WAIT_MS)


def tap(page, vehicle, button: int) -> None:
    """Press and release a pad button, the press held until the page's script has seen it."""
    pad(page, button=button, pressed=True)
    page.wait_for_function(
        f"() => window.__quadgsPilotState.buttons[{button}] === true", timeout=PAGE_WAIT_MS
    )
    pad(page, button=button, pressed=False)


@pytest.fixture(scope="module")
def dashboard():
    dash = start_dashboard()
    yield dash
    assert dash.stop() == 0, "\n".join(dash.output)


@pytest.fixture(scope="module")
def context(browser):
    ctx = browser.new_context(viewport={"width": 1400, "height": 900})
    ctx.add_init_script(FAKE_PAD)
    yield ctx
    ctx.close()


@pytest.fixture(scope="module")
def page(context, dashboard, vehicle):
    tab = context.new_page()
    tab.goto(dashboard.url)
    tab.locator("#quadgs-kill").wait_for(timeout=30_000)
    assert vehicle.wait_line(lambda v: True, timeout_s=20.0), "no telemetry from the vehicle"
    tab.get_by_text(f"Gamepad: {PAD_ID} (standard mapping)").wait_for(timeout=PAGE_WAIT_MS)
    pilot_online(tab)
    yield tab
    tab.close()


def test_pad_arms_only_with_the_stick_down_climbs_holds_rolls_and_kills(page, vehicle):
    # Button 0 with the left stick centred: refused, and the vehicle stays disarmed.
    tap(page, vehicle, 0)
    page.get_by_text("hold the height stick fully down").first.wait_for(timeout=PAGE_WAIT_MS)
    after = vehicle.wait_line(lambda v: True, timeout_s=2.0, after_s=time.time())
    assert after is not None and after.values["armed"] == 0, "the pad armed with the stick up"
    # Left stick fully down (W3C: +1 is down), then button 0: armed.
    pad(page, axes=[None, 1.0])
    pressed_s = time.time()
    tap(page, vehicle, 0)
    armed = vehicle.wait_line(lambda v: v["armed"] == 1, timeout_s=5.0, after_s=pressed_s)
    assert armed is not None, "button 0 with the stick down did not arm"
    # Left stick full up: the height reference climbs at the climb rate...
    climb_s = time.time()
    pad(page, axes=[None, -1.0])
    rising = vehicle.wait_line(lambda v: v["z_ref"] > 0.45, timeout_s=10.0, after_s=climb_s)
    assert rising is not None, "full up on the left stick did not raise the height reference"
    # ...and when the stick is let go the height is held where it was.
    pad(page, axes=[None, 0.0])
    let_go_s = time.time()
    first = vehicle.wait_line(lambda v: True, timeout_s=2.0, after_s=let_go_s + 0.5)
    assert first is not None
    held_ref = first.values["z_ref"]
    assert held_ref > 0.45
    truth = vehicle.wait_truth(lambda t: t["h"] > 0.35, timeout_s=10.0, after_s=climb_s)
    assert truth is not None, "the vehicle did not climb in its truth"
    later = vehicle.wait_line(lambda v: True, timeout_s=2.0, after_s=time.time() + 1.0)
    assert later is not None and abs(later.values["z_ref"] - held_ref) < 0.011, (
        f"height not held: {held_ref} then {later.values['z_ref']}"
    )
    # Right stick right: roll right at full stick (10 deg); the page shows the stick.
    roll_s = time.time()
    pad(page, axes=[None, None, 1.0])
    rolled = vehicle.wait_line(lambda v: v["phi_ref"] > 9 * DEG, timeout_s=5.0, after_s=roll_s)
    assert rolled is not None, "the right stick did not roll the vehicle right"
    page.wait_for_function(
        "() => document.getElementById('quadgs-pad-sticks').textContent.includes(' 10.0 deg')",
        timeout=PAGE_WAIT_MS,
    )
    pad(page, axes=[None, None, 0.0])
    level = vehicle.wait_line(lambda v: abs(v["phi_ref"]) < 1e-3, 5.0, after_s=time.time())
    assert level is not None, "the centred right stick did not level the vehicle"
    # Button 1: KILL, all motors at 0 in the vehicle's telemetry.
    kill_s = time.time()
    tap(page, vehicle, 1)
    stopped = vehicle.wait_line(motors_stopped, timeout_s=KILL_DEADLINE_S, after_s=kill_s)
    assert stopped is not None, "button 1 did not KILL"


def test_remapping_is_remembered_per_pad_and_an_axis_can_be_absolute(page, vehicle):
    page.locator("#quadgs-pad-settings summary").click()
    page.locator("#quadgs-pad-roll-invert").check()
    saved = page.evaluate(f"() => JSON.parse(localStorage.getItem('quadgs.pad.' + {PAD_ID!r}))")
    assert saved["roll"]["invert"] is True, saved
    # A new page load (a new tab) finds the pad's settings again.
    page.reload()
    page.get_by_text(f"Gamepad: {PAD_ID} (standard mapping)").wait_for(timeout=PAGE_WAIT_MS)
    pilot_online(page)
    fly_here(page)
    assert page.locator("#quadgs-pad-roll-invert").is_checked()
    roll_s = time.time()
    pad(page, axes=[None, None, 1.0])
    inverted = vehicle.wait_line(lambda v: v["phi_ref"] < -9 * DEG, 5.0, after_s=roll_s)
    assert inverted is not None, "the inverted roll axis did not roll left"
    pad(page, axes=[None, None, 0.0])
    # The height axis as an absolute lever: its position is the height reference.
    page.locator("#quadgs-pad-settings summary").click()
    page.locator("#quadgs-pad-roll-invert").uncheck()
    page.locator("#quadgs-pad-climb-mode").select_option("absolute")
    lever_s = time.time()
    pad(page, axes=[None, -0.2])  # inverted: +0.2, i.e. 60 % of the lever: 0.6 m
    lever = vehicle.wait_line(lambda v: abs(v["z_ref"] - 0.6) < 0.01, 5.0, after_s=lever_s)
    assert lever is not None, "the absolute height axis did not set the height reference"
    page.locator("#quadgs-pad-climb-mode").select_option("rate")
    pad(page, axes=[None, 0.0])


def test_instruments_draw_the_telemetry(page, vehicle, tmp_path):
    page.wait_for_function("() => window.__quadgsInstFrames > 20", timeout=PAGE_WAIT_MS)
    # The canvas is drawn, not blank: sky and ground colours both present.
    colours = page.evaluate(
        """() => {
            const c = document.getElementById('quadgs-instruments');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            let sky = 0, ground = 0;
            for (let i = 0; i < d.length; i += 4) {
                if (d[i] === 0x3b && d[i + 1] === 0x82 && d[i + 2] === 0xc4) sky++;
                if (d[i] === 0x8a && d[i + 1] === 0x5a && d[i + 2] === 0x2b) ground++;
            }
            return [sky, ground];
        }"""
    )
    assert min(colours) > 1000, f"the horizon is not drawn: {colours}"
    page.locator("#quadgs-instruments").screenshot(path=str(tmp_path / "instruments.png"))


def test_on_screen_stick_rolls_while_dragged_and_springs_back(page, vehicle):
    stick = page.locator("#quadgs-stick")
    stick.scroll_into_view_if_needed()
    box = stick.bounding_box()
    assert box is not None
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] - 1, cy, steps=4)
    drag_s = time.time()
    rolled = vehicle.wait_line(lambda v: v["phi_ref"] > 5 * DEG, timeout_s=5.0, after_s=drag_s)
    page.mouse.up()
    assert rolled is not None, "dragging the on-screen stick right did not roll right"
    released_s = time.time()
    back = vehicle.wait_line(lambda v: abs(v["phi_ref"]) < 1e-3, 5.0, after_s=released_s)
    assert back is not None, "the on-screen stick did not spring back"


def test_held_keys_fly_while_held(page, vehicle):
    page.locator("body").click(position={"x": 900, "y": 500})  # the 3D view: nothing focused
    page.evaluate("() => document.activeElement && document.activeElement.blur()")
    held_s = time.time()
    page.keyboard.down("ArrowRight")
    rolled = vehicle.wait_line(lambda v: v["phi_ref"] > 9 * DEG, timeout_s=5.0, after_s=held_s)
    still = vehicle.wait_line(lambda v: True, timeout_s=3.0, after_s=time.time() + 1.0)
    page.keyboard.up("ArrowRight")
    assert rolled is not None, "holding the right arrow did not roll right"
    assert still is not None and still.values["phi_ref"] > 9 * DEG, "a held key stopped flying"
    back = vehicle.wait_line(lambda v: abs(v["phi_ref"]) < 1e-3, 5.0, after_s=time.time())
    assert back is not None, "releasing the key did not level the vehicle"


def test_pad_lost_mid_flight_centres_and_says_so(page, vehicle):
    pad(page, axes=[None, 1.0, 0.0])
    pressed_s = time.time()
    tap(page, vehicle, 0)
    assert vehicle.wait_line(lambda v: v["armed"] == 1, 5.0, after_s=pressed_s)
    pad(page, axes=[None, 0.0, 1.0])
    assert vehicle.wait_line(lambda v: v["phi_ref"] > 9 * DEG, 5.0, after_s=time.time())
    lost_s = time.time()
    pad(page, connected=False)
    page.get_by_text("disconnected: roll and pitch centred").first.wait_for(timeout=PAGE_WAIT_MS)
    centred = vehicle.wait_line(lambda v: abs(v["phi_ref"]) < 1e-3, 5.0, after_s=lost_s)
    assert centred is not None, "a lost pad left the roll setpoint where it was"
    kill_s = time.time()
    page.keyboard.press("k")
    assert vehicle.wait_line(motors_stopped, timeout_s=KILL_DEADLINE_S, after_s=kill_s), (
        "key K did not KILL"
    )


def test_pad_back_after_the_failsafe_landed_arms_again(page, vehicle):
    # The pad flies, then goes away mid-flight: nothing is pressed, the vehicle's own
    # failsafe lands it and its landing cut stops the motors (latched in the firmware).
    pad(page, axes=[0.0, 0.0, 0.0, 0.0], connected=True)
    page.get_by_text(f"Gamepad: {PAD_ID} (standard mapping)").wait_for(timeout=PAGE_WAIT_MS)
    pad(page, axes=[None, 1.0])
    pressed_s = time.time()
    tap(page, vehicle, 0)
    assert vehicle.wait_line(lambda v: v["armed"] == 1, 5.0, after_s=pressed_s)
    pad(page, axes=[None, -1.0])
    assert vehicle.wait_line(lambda v: v["z_ref"] > 0.3, 10.0, after_s=time.time())
    pad(page, axes=[None, 0.0])
    lost_s = time.time()
    pad(page, connected=False)
    page.get_by_text("disconnected: roll and pitch centred").first.wait_for(timeout=PAGE_WAIT_MS)
    landed = vehicle.wait_line(motors_stopped, timeout_s=20.0, after_s=lost_s)
    assert landed is not None, "the failsafe did not land the vehicle"
    # The pad comes back; stick fully down and button 0 must arm again.
    pad(page, axes=[None, 1.0], connected=True)
    page.wait_for_function(
        "() => document.getElementById('quadgs-pad-lost').textContent === ''",
        timeout=PAGE_WAIT_MS,
    )
    pressed_s = time.time()
    tap(page, vehicle, 0)
    armed = vehicle.wait_line(lambda v: v["armed"] == 1, timeout_s=5.0, after_s=pressed_s)
    assert armed is not None, "button 0 with the stick down did not arm after the pad came back"
    pad(page, axes=[None, -1.0])
    climb_s = time.time()
    rising = vehicle.wait_line(lambda v: v["z_ref"] > 0.2, timeout_s=10.0, after_s=climb_s)
    pad(page, axes=[None, 0.0])
    assert rising is not None, "the returned pad's height stick did not climb"
    kill_s = time.time()
    tap(page, vehicle, 1)
    assert vehicle.wait_line(motors_stopped, timeout_s=KILL_DEADLINE_S, after_s=kill_s), (
        "button 1: no KILL"
    )


def test_on_screen_arm_after_the_failsafe_landed_arms_again(page, vehicle):
    # As above, the pad flies and is lost mid-flight, and the failsafe lands the vehicle...
    pad(page, axes=[0.0, 1.0, 0.0, 0.0], connected=True)
    page.get_by_text(f"Gamepad: {PAD_ID} (standard mapping)").wait_for(timeout=PAGE_WAIT_MS)
    tap(page, vehicle, 0)
    assert vehicle.wait_line(lambda v: v["armed"] == 1, 5.0, after_s=time.time())
    pad(page, axes=[None, -1.0])
    assert vehicle.wait_line(lambda v: v["z_ref"] > 0.3, 10.0, after_s=time.time())
    pad(page, axes=[None, 0.0])
    lost_s = time.time()
    pad(page, connected=False)
    told = page.get_by_text("roll and pitch centred; the vehicle's failsafe takes over")
    told.first.wait_for(timeout=PAGE_WAIT_MS)
    landed = vehicle.wait_line(motors_stopped, timeout_s=20.0, after_s=lost_s)
    assert landed is not None, "the failsafe did not land the vehicle"
    # ...then, with no pad, the pilot lowers the height slider and presses the page's ARM.
    set_height(page, 0.0)
    told.first.wait_for(state="hidden", timeout=PAGE_WAIT_MS)  # the station took the input
    pressed_s = time.time()
    press(page, "ARM (height stick down)")
    armed = vehicle.wait_line(lambda v: v["armed"] == 1, timeout_s=5.0, after_s=pressed_s)
    assert armed is not None, "the on-screen ARM did not arm after the failsafe landing"
    killed_s = kill_from_page(page)
    assert vehicle.wait_line(motors_stopped, timeout_s=KILL_DEADLINE_S, after_s=killed_s), (
        "KILL: no stop"
    )
