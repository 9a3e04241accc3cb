"""The dashboard in real headless chromium against the real ``quadgs`` on a free port.

One ``quadgs`` process (with its built-in simulated vehicle) and one browser serve the whole
module; the tests run in file order and each leaves the vehicle in a known state. What the
vehicle does is judged by an independent zenoh session on the vehicle itself (its telemetry
and its ground truth), not by what the station believes.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from quadgs.protocol.recording import read_recording
from tests.gs_support import (
    CHROMIUM,
    INPUT_GAP_S,
    KILL_DEADLINE_S,
    PAGE_WAIT_MS,
    kill_from_page,
    motors_stopped,
    open_dashboard_page,
    plot_data,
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

#: The README's picture; refreshed only on request (QUADGS_UPDATE_SCREENSHOT=1), so that a
#: test run leaves the checkout as it found it.
DOCS_SCREENSHOT = Path(__file__).resolve().parents[1] / "docs" / "screenshot.png"


@pytest.fixture(scope="module")
def record_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("recordings")


@pytest.fixture(scope="module")
def dashboard(record_dir):
    dash = start_dashboard(["--record", str(record_dir)])
    yield dash
    assert dash.stop() == 0, "\n".join(dash.output)


@pytest.fixture(scope="module")
def page(browser, dashboard, vehicle):
    tab = open_dashboard_page(browser, dashboard.url)
    yield tab
    if not tab.is_closed():
        tab.close()


def arm_on_the_floor(page, vehicle) -> None:
    # The height must not share viser's 50 ms input window with ARM: wait until it arrived.
    assert set_height_seen(page, vehicle, 0.0) is not None, "the stick-down height never came"
    pressed_s = time.time()
    disarmed = vehicle.wait_line(lambda v: v["armed"] == 0, timeout_s=2.0, after_s=pressed_s)
    assert disarmed is not None, "the vehicle was armed before ARM was pressed"
    press(page, "ARM (height stick down)")
    armed = vehicle.wait_line(lambda v: v["armed"] == 1, timeout_s=5.0, after_s=pressed_s)
    assert armed is not None, "ARM did not arm"


def test_page_loads_with_state_and_help(page, vehicle, tmp_path):
    assert vehicle.wait_line(lambda v: True, timeout_s=20.0), "no telemetry from the vehicle"
    page.get_by_text("link up").wait_for(timeout=10_000)
    page.get_by_text("you fly").wait_for()
    page.get_by_text("firmware v2").wait_for()
    page.get_by_text("How to fly (one minute)").wait_for()
    assert page.locator(".uplot").count() >= 5
    page.screenshot(path=str(tmp_path / "loaded.png"))
    assert (tmp_path / "loaded.png").stat().st_size > 10_000


def test_arm_is_refused_unless_the_stick_is_down_then_arms(page, vehicle):
    assert set_height_seen(page, vehicle, 0.3) is not None, "the height 0.3 m never came"
    page.get_by_role("button", name="ARM (height stick down)").click()  # a real mouse click
    page.get_by_text("ARM refused:").first.wait_for(timeout=PAGE_WAIT_MS)
    after = vehicle.wait_line(lambda v: True, timeout_s=2.0, after_s=time.time())
    assert after is not None and after.values["armed"] == 0, "a refused ARM armed the vehicle"
    arm_on_the_floor(page, vehicle)


def test_raising_height_climbs_in_truth_and_on_the_page(page, vehicle, tmp_path):
    start = time.time()
    set_height(page, 0.5)
    truth = vehicle.wait_truth(lambda t: t["h"] > 0.35, timeout_s=10.0, after_s=start)
    assert truth is not None, "the vehicle did not climb above 0.35 m in its truth"
    line = vehicle.wait_line(
        lambda v: v["z"] > 0.35 and v["z_ref"] > 0.45, timeout_s=5.0, after_s=start
    )
    assert line is not None, "the vehicle's telemetry did not show the climb"
    # The page's readout and its height plot show the climb too.
    page.wait_for_function(
        "() => parseFloat(document.getElementById('quadgs-z')?.textContent) > 0.3",
        timeout=PAGE_WAIT_MS,
    )
    height = plot_data(page, "Height")
    assert height is not None and max(height[1]) > 0.3, "the height plot did not show the climb"
    dismiss_notifications(page)
    page.screenshot(path=str(tmp_path / "flying.png"))
    if os.environ.get("QUADGS_UPDATE_SCREENSHOT") == "1":
        page.screenshot(path=str(DOCS_SCREENSHOT))


def test_roll_stick_springs_back_on_release_and_keys_nudge(page, vehicle):
    thumb = slider(page, "Roll [deg]")
    box = thumb.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 60, y, steps=4)
    held = vehicle.wait_line(lambda v: v["phi_ref"] > 0.02, timeout_s=3.0, after_s=time.time())
    assert held is not None, "dragging the roll stick did not roll the setpoint"
    released_s = time.time()
    page.mouse.up()
    back = vehicle.wait_line(lambda v: abs(v["phi_ref"]) < 1e-3, 2.0, after_s=released_s)
    assert back is not None, "the roll stick did not spring back on release"
    # Key 4 rolls left while pressed (auto-repeat), then springs back by itself.
    pressed_s = time.time()
    page.locator("body").press("4")
    nudged = vehicle.wait_line(lambda v: v["phi_ref"] < -0.05, 2.0, after_s=pressed_s)
    assert nudged is not None, "key 4 did not roll left"
    assert vehicle.wait_line(lambda v: abs(v["phi_ref"]) < 1e-3, 3.0, after_s=nudged.wall_s)


def test_kill_on_pointer_down_stops_the_motors(page, vehicle):
    # How fast is the kill-path benchmark's (benchmarks/bench_gs_kill_path.py, 200 ms budget):
    # a loaded machine would make a latency bound here fail for the wrong reason.
    running = vehicle.wait_line(lambda v: v["pwm1"] > 0, timeout_s=5.0, after_s=time.time())
    assert running is not None, "motors not running"
    clicked_s = kill_from_page(page)
    line = vehicle.wait_line(motors_stopped, timeout_s=KILL_DEADLINE_S, after_s=clicked_s)
    assert line is not None, "KILL did not stop the motors"
    page.get_by_text("KILL latched").wait_for(timeout=PAGE_WAIT_MS)


def test_kill_survives_another_input_within_50_ms(page, vehicle):
    arm_on_the_floor(page, vehicle)
    raised_s = time.time()
    set_height(page, 0.4)
    running = vehicle.wait_line(lambda v: v["pwm1"] > 1100, timeout_s=5.0, after_s=raised_s)
    assert running is not None, "motors not running"
    thumb = slider(page, "Roll [deg]")
    thumb.focus()
    # The click, then at once another input: the race that loses a control-panel click.
    race = page.evaluate(
        """() => {
            const b = document.getElementById('quadgs-kill');
            const thumb = document.activeElement;
            b.dispatchEvent(new PointerEvent('pointerdown', {bubbles: true}));
            const t0 = window.__quadgsKill;
            thumb.dispatchEvent(new KeyboardEvent('keydown', {key: 'ArrowRight', bubbles: true}));
            return [t0 / 1000, (Date.now() - t0) / 1000];
        }"""
    )
    # Both events are dispatched in one synchronous script, so viser's throttle timer cannot
    # run between them: they share its 50 ms window by construction, whatever the load.
    clicked_s, _ = race
    line = vehicle.wait_line(motors_stopped, timeout_s=KILL_DEADLINE_S, after_s=clicked_s)
    assert line is not None, "KILL was lost in the race"


def test_the_fleet_tab_lists_the_vehicle_and_kill_all_stops_it(page, vehicle):
    # ARM releases the KILL the tests above left latched; the vehicle showed it armed, so the
    # ARM has left viser's input window and the height below cannot replace it.
    arm_on_the_floor(page, vehicle)
    start = time.time()
    set_height(page, 0.5)  # in flight: on the floor with the stick down it would stop by itself
    assert vehicle.wait_truth(lambda t: t["h"] > 0.2, timeout_s=15.0, after_s=start) is not None
    page.get_by_role("tab", name="Fleet").click()
    page.locator('[data-vehicle="sim"][data-state="live"]').wait_for(timeout=5000)
    assert "ARMED" in page.locator('[data-vehicle="sim"]').inner_text()
    pressed = time.time()
    press(page, "KILL ALL")
    assert vehicle.wait_line(motors_stopped, timeout_s=KILL_DEADLINE_S, after_s=pressed)
    page.get_by_role("tab", name="Log").click()
    page.get_by_text("KILL ALL sent to sim").first.wait_for(timeout=10_000)


def test_take_over_and_the_pilot_leaving_centres_and_lets_the_failsafe_land(
    browser, dashboard, page, vehicle
):
    arm_on_the_floor(page, vehicle)
    set_height(page, 0.5)
    watcher = open_dashboard_page(browser, dashboard.url, size=(900, 600))
    try:
        watcher.get_by_text("watching").wait_for(timeout=10_000)
        assert slider(watcher, "Height [m]").get_attribute("aria-disabled") == "true"
        press(watcher, "Take control")
        watcher.get_by_text("you fly").wait_for(timeout=PAGE_WAIT_MS)
        page.get_by_text("watching").wait_for(timeout=PAGE_WAIT_MS)
        # The new pilot rolls right with the keyboard (the roll slider's arrow keys).
        thumb = slider(watcher, "Roll [deg]")
        thumb.focus()
        pressed_s = time.time()
        for _ in range(4):  # 0.5 deg a step
            thumb.press("ArrowRight")
        rolled = vehicle.wait_line(lambda v: v["phi_ref"] > 0.02, 3.0, after_s=pressed_s)
        assert rolled is not None, "the new pilot's roll did not reach the vehicle"
        left_s = time.time()
        watcher.close()
        centred = vehicle.wait_line(lambda v: abs(v["phi_ref"]) < 1e-3, 3.0, after_s=left_s)
        assert centred is not None, "roll did not return to centre"
        assert centred.values["z_ref"] > 0.45, "the height reference changed silently"
        # Then the station falls silent and the vehicle's own failsafe brings it down.
        landing = vehicle.wait_line(lambda v: v["z_ref"] < 0.35, 15.0, after_s=left_s)
        assert landing is not None, "the failsafe did not take over"
    finally:
        if not watcher.is_closed():
            watcher.close()
    clicked_s = kill_from_page(page)
    assert vehicle.wait_line(motors_stopped, KILL_DEADLINE_S, after_s=clicked_s), "KILL failed"


def test_every_flight_was_recorded_and_replays_into_the_plots(page, vehicle, record_dir):
    files = sorted(record_dir.glob("*.csv"))
    # A flight ends 2 s after telemetry shows the vehicle disarmed, so the ARMs above fill
    # one to three files, depending on how soon each followed the previous KILL; together
    # they hold every take-off.
    take_offs = 0
    for path in files:
        armed = read_recording(path, strict=False).data["armed"]
        take_offs += int(armed[0] == 1) + int(np.sum(np.diff(armed) > 0))
    assert take_offs >= 3
    page.get_by_role("tab", name="Record").click()
    listed = page.get_by_text(files[0].name)
    listed.first.wait_for(timeout=PAGE_WAIT_MS)
    choose(page, "Recording", files[0].name)
    press(page, "Replay this recording")
    page.get_by_text(f"Replay of {files[0].name}").wait_for(timeout=PAGE_WAIT_MS)
    page.wait_for_function(
        "() => !document.getElementById('quadgs-readout')?.dataset.rx"
        " && document.getElementById('quadgs-z')",
        timeout=PAGE_WAIT_MS,
    )
    # The height plot now draws the file: its points are the recording's (t, z) rows.
    recording = read_recording(files[0], strict=False)
    t_s = recording.data["t_ms"] / 1000.0
    t_s, z_m = t_s - t_s[0], recording.data["z"]
    page.wait_for_function(
        "() => Object.values(window.__viserTestpoints?.uplots ?? {}).some(c =>"
        " c.chart.root.querySelector('.u-title')?.textContent === 'Height'"
        " && c.chart.data[0].length > 10 && c.chart.data[0][0] >= 0)",
        timeout=PAGE_WAIT_MS,
    )
    x, z_plotted = plot_data(page, "Height")[:2]
    # (rows are 20 ms apart; the page may carry float32)
    rows = np.searchsorted(t_s, np.asarray(x) - 1e-3)
    np.testing.assert_allclose(t_s[rows], x, atol=1e-3)
    np.testing.assert_allclose(z_m[rows], z_plotted, atol=1e-4)
    # A chapter-9 estimator run over the recording, drawn beside the firmware's own.
    choose(page, "Overlay estimator", "ekf")
    page.get_by_text("Overlay: the ekf estimator run over this recording.").wait_for(timeout=10_000)
    page.get_by_text("Estimator overlay (replay)").wait_for(timeout=PAGE_WAIT_MS)
    press(page, "Play / pause")
    time.sleep(INPUT_GAP_S)  # two clicks: viser's 50 ms input window would keep only one
    press(page, "Back to live")
    page.get_by_text("Live · last 10 s").wait_for(timeout=10_000)
    # ... and the plots draw live telemetry again: times before now, not the file's.
    page.wait_for_function(
        "() => Object.values(window.__viserTestpoints?.uplots ?? {}).some(c =>"
        " c.chart.root.querySelector('.u-title')?.textContent === 'Height'"
        " && c.chart.data[0].length > 10 && c.chart.data[0].at(-1) <= 0)",
        timeout=10_000,
    )


def choose(page, label: str, option: str) -> None:
    """Pick ``option`` in the viser dropdown labelled ``label``."""
    target = page.locator("label", has_text=label).first.get_attribute("for")
    page.locator(f'[id="{target}"]').click()
    page.get_by_role("option", name=option, exact=True).click()


def dismiss_notifications(page) -> None:
    """Close viser's own toasts (the software-WebGL warning) so the screenshot shows the page."""
    page.evaluate(
        "() => document.querySelectorAll('.mantine-Notification-closeButton')"
        ".forEach(b => b.click())"
    )
    page.wait_for_function(  # the toasts animate out
        "() => !document.querySelector('.mantine-Notification-root')", timeout=PAGE_WAIT_MS
    )
