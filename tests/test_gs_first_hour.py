"""The dashboard's first hour as a new user meets it, and the position trail, in real headless
chromium against the real ``quadgs`` and its simulated vehicle: the height reference before any
tab connects, a watching tab's height box, the slider value bubble, the trail.

The CLI's first-hour findings (a busy port, a taken vehicle endpoint, viser's warning about
tabs that closed) are in test_gs_cli.py.
The tests run in file order on one vehicle.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest

from tests.gs_support import (
    CHROMIUM,
    KILL_DEADLINE_S,
    PAGE_WAIT_MS,
    kill_from_page,
    motors_stopped,
    open_dashboard_page,
    press,
    set_height,
    set_height_seen,
    slider,
    start_dashboard,
)

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason="needs Debian's chromium"),
]
playwright_api = pytest.importorskip("playwright.sync_api")

#: The vehicle's first seconds of telemetry, with no tab open yet [s].
BOOT_S = 3.0
#: The README's picture of the instruments and the 3D view with its trail; refreshed only
#: with QUADGS_UPDATE_SCREENSHOT=1.
DOCS_INSTRUMENTS = Path(__file__).resolve().parents[1] / "docs" / "instruments.png"
#: Points in the trail's line segments: (TRAIL_POINTS - 1) segments x 2 ends x 3 coordinates.
TRAIL_FLOATS = (80 - 1) * 2 * 3


@pytest.fixture(scope="module")
def dashboard():
    dash = start_dashboard()
    yield dash
    assert dash.stop() == 0, "\n".join(dash.output)


@pytest.fixture(scope="module")
def page(browser, dashboard, vehicle, boot_lines):
    tab = open_dashboard_page(browser, dashboard.url, size=(1280, 800))
    assert vehicle.wait_line(lambda v: True, timeout_s=20.0), "no telemetry from the vehicle"
    yield tab
    tab.close()


@pytest.fixture(scope="module")
def boot_lines(dashboard, vehicle):
    """The vehicle's telemetry of its first seconds, before any tab connected."""
    assert vehicle.wait_line(lambda v: True, timeout_s=20.0), "no telemetry from the vehicle"
    first = vehicle.lines[0].wall_s
    assert vehicle.wait_line(lambda v: True, timeout_s=5.0, after_s=first + BOOT_S)
    return [line for line in vehicle.lines if line.wall_s <= first + BOOT_S]


@pytest.fixture(scope="module")
def watcher(browser, dashboard, page, vehicle):
    """A second tab, opened after the pilot's tab set the height to 0.04 m; it watches."""
    set_height(page, 0.04)
    assert vehicle.wait_line(lambda v: abs(v["z_ref"] - 0.04) < 0.006, 5.0, after_s=time.time())
    tab = open_dashboard_page(browser, dashboard.url, size=(800, 600))
    tab.get_by_text("watching").wait_for(timeout=PAGE_WAIT_MS)
    yield tab
    if not tab.is_closed():
        tab.close()


def height_box(page):
    """The number box beside the height slider."""
    thumb = slider(page, "Height [m]")
    return thumb.locator("xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]//input").last


def test_before_any_tab_the_vehicle_holds_the_stick_down_reference(boot_lines):
    # v2 boots with h_ref = 0.5 m; the station's stick is down. The first height plot drew
    # that 0.5 m reference for the time before a tab connected.
    full = [line.values for line in boot_lines if "z_ref" in line.values]
    assert full, "no full telemetry line in the vehicle's first seconds"
    held = [v["z_ref"] for v in full[-10:]]
    assert max(held) < 0.011, f"the vehicle still holds z_ref {held} with the stick down"


def test_a_watching_tab_shows_the_height_setpoint_of_now(page, watcher):
    box = height_box(watcher)
    assert abs(float(box.input_value()) - 0.04) < 1e-6, box.input_value()
    # The pilot moves the stick: the watcher's box follows, not what it had at load.
    set_height(page, 0.03)
    watcher.wait_for_function(
        "(box) => Math.abs(Number(box.value) - 0.03) < 1e-6",
        arg=box.element_handle(),
        timeout=PAGE_WAIT_MS,
    )


def test_the_slider_value_bubble_never_covers_the_controls(page):
    thumb = slider(page, "Roll [deg]")
    thumb.scroll_into_view_if_needed()
    box = thumb.bounding_box()
    assert box is not None
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 30, y, steps=3)
    try:
        # Mantine's bubble is drawn while the thumb is dragged; the number box shows the value.
        labels = page.locator(".mantine-Slider-label")
        shown = [labels.nth(i).is_visible() for i in range(labels.count())]
    finally:
        page.mouse.up()
    assert not any(shown), f"{sum(shown)} slider value bubbles drawn over the controls"


def test_the_simulated_vehicle_leaves_a_trail_of_its_true_position(page, vehicle, tmp_path):
    # The height must not share viser's 50 ms input window with ARM: wait until it arrived.
    assert set_height_seen(page, vehicle, 0.0) is not None, "the stick-down height never came"
    pressed_s = time.time()
    press(page, "ARM (height stick down)")
    assert vehicle.wait_line(lambda v: v["armed"] == 1, 5.0, after_s=pressed_s), "ARM failed"
    set_height(page, 0.5)  # the vehicle showed the ARM: it left the input window
    assert vehicle.wait_truth(lambda t: t["h"] > 0.3, 15.0, after_s=pressed_s), "no climb"
    page.evaluate("() => document.activeElement && document.activeElement.blur()")
    rolled_s = time.time()
    page.keyboard.press("6")  # a roll nudge: the vehicle drifts east
    moved = vehicle.wait_truth(lambda t: t["y"] > 0.3, 10.0, after_s=rolled_s)
    assert moved is not None, "the vehicle did not drift east"
    # The page draws the path (a fixed-length line that spans it) and says where it is.
    page.wait_for_function(
        f"""() => {{
            const t = window.__viserSceneTree?.getState()['/trail'];
            const p = t?.message?.props?.points;
            if (!t?.visibility || !p || p.length !== {TRAIL_FLOATS}) return false;
            let lo = Infinity, hi = -Infinity;
            for (let i = 1; i < p.length; i += 3) {{
                lo = Math.min(lo, p[i]);
                hi = Math.max(hi, p[i]);
            }}
            return hi - lo > 0.25;  // scene y is west: the drift east spans it
        }}""",
        timeout=PAGE_WAIT_MS,
    )
    page.wait_for_function(
        """() => {
            const m = document.getElementById('quadgs-position')?.textContent
                      .match(/E ([-+][0-9.]+)/);
            return m && Number(m[1]) > 0.6;
        }""",
        timeout=PAGE_WAIT_MS,
    )
    picture = tmp_path / "instruments.png"
    for close in page.locator(".mantine-Notification-closeButton").all():
        close.dispatch_event("click")  # viser's "software WebGL" note covers the 3D view
    page.wait_for_function("() => window.__quadgsInstFrames > 20", timeout=PAGE_WAIT_MS)
    # The picture: the pilot panel (instruments) and the 3D view beside it, not the plots.
    right = page.evaluate(
        """() => Math.max(...Array.from(document.querySelectorAll('canvas'))
                              .map(c => c.getBoundingClientRect().right))"""
    )
    page.screenshot(path=str(picture), clip={"x": 0, "y": 0, "width": right, "height": 520})
    clicked_s = kill_from_page(page)
    assert vehicle.wait_line(motors_stopped, timeout_s=KILL_DEADLINE_S, after_s=clicked_s), (
        "KILL failed"
    )
    if os.environ.get("QUADGS_UPDATE_SCREENSHOT") == "1":
        shutil.copy(picture, DOCS_INSTRUMENTS)
