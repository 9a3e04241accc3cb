"""Pilot-input benchmarks: KILL press to all motors at 0, and the instruments' frame rate.

Run from the repository root::

    .venv/bin/python benchmarks/bench_gs_pilot.py --out /tmp/bench_pilot

It starts the real ``quadgs`` (built-in simulated vehicle) on free ports, drives it from
Debian's headless chromium with a stand-in gamepad (the tests' ``navigator.getGamepads``
script) and judges the vehicle through an independent zenoh session.

- kill latency: from the press on the page's clock (the KILL button's ``pointerdown``, or the
  pad's KILL button as the page's script sees it) to the first telemetry line with
  ``armed = 0`` and all PWM at 0 that the observer receives (the same machine's wall clock).
- instruments: frames the horizon canvas drew per second over a window while hovering, and
  the page's own animation frames per second in the same window (the ceiling).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.gs_support import (
    VehicleObserver,
    kill_from_page,
    launch_chromium,
    motors_stopped,
    start_dashboard,
)
from tests.test_gs_pilot_browser import FAKE_PAD, pad

RAF_COUNTER = """() => {
    window.__benchRaf = 0;
    const count = () => { window.__benchRaf += 1; requestAnimationFrame(count); };
    requestAnimationFrame(count);
}"""


def open_pad_page(playwright, url: str):
    """A 1600x1000 chromium tab on the dashboard at ``url`` with the fake pad connected,
    returned once the page has its KILL button and sees the pad: ``(browser, page)``."""
    browser = launch_chromium(playwright)
    context = browser.new_context(viewport={"width": 1600, "height": 1000})
    context.add_init_script(FAKE_PAD)
    page = context.new_page()
    page.goto(url)
    page.locator("#quadgs-kill").wait_for(timeout=60_000)
    page.wait_for_function("() => window.__quadgsPilotState?.padId", timeout=60_000)
    return browser, page


def arm_and_climb(page, vehicle: VehicleObserver) -> None:
    """ARM with the pad's left stick down, climb until the motors run, then let go."""
    pad(page, axes=[0.0, 1.0, 0.0, 0.0])
    time.sleep(0.2)
    press_button(page, 0)
    if vehicle.wait_line(lambda v: v["armed"] == 1, timeout_s=5.0, after_s=time.time() - 1) is None:
        raise RuntimeError("the pad did not arm the vehicle")
    pad(page, axes=[None, -1.0])
    if vehicle.wait_line(lambda v: v["pwm1"] > 1100, timeout_s=10.0) is None:
        raise RuntimeError("the motors did not start")
    pad(page, axes=[None, 0.0])


def press_button(page, button: int) -> float:
    """Press a pad button until the page's script has seen it; the page's time of that [s]."""
    pad(page, button=button, pressed=True)
    page.wait_for_function(f"() => window.__quadgsPilotState.buttons[{button}] === true")
    seen_s = page.evaluate("() => (window.__quadgsKill || Date.now()) / 1000")
    pad(page, button=button, pressed=False)
    return seen_s


def kill_latency(page, vehicle: VehicleObserver, source: str) -> float:
    arm_and_climb(page, vehicle)
    pressed_s = kill_from_page(page) if source == "button" else press_button(page, 1)
    line = vehicle.wait_line(motors_stopped, timeout_s=3.0, after_s=pressed_s)
    if line is None:
        raise RuntimeError("KILL did not stop the motors")
    return line.wall_s - pressed_s


def summary(values: list[float]) -> dict[str, object]:
    a = np.asarray(values)
    return {
        "n": len(a),
        "values_ms": [round(float(v) * 1e3, 1) for v in a],
        "p50_ms": float(np.percentile(a, 50) * 1e3),
        "max_ms": float(a.max() * 1e3),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="/tmp/bench_pilot", help="directory for the JSON")
    parser.add_argument("--kills", type=int, default=20, help="KILL presses per source")
    parser.add_argument("--window", type=float, default=10.0, help="frame-rate window [s]")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from playwright.sync_api import sync_playwright

    results: dict[str, object] = {}
    dash = start_dashboard()
    vehicle = VehicleObserver(dash.endpoint)
    try:
        vehicle.wait_line(lambda v: True, timeout_s=20.0)
        with sync_playwright() as p:
            browser, page = open_pad_page(p, dash.url)
            for source in ("button", "pad"):
                trials = [
                    kill_latency(page, vehicle, source)
                    for _ in tqdm(range(args.kills), desc=f"kill by {source}", unit="kill")
                ]
                results[f"kill_{source}"] = summary(trials)
            arm_and_climb(page, vehicle)
            page.evaluate(RAF_COUNTER)
            f0 = page.evaluate("window.__quadgsInstFrames")
            r0 = page.evaluate("window.__benchRaf")
            t0 = time.monotonic()
            time.sleep(args.window)
            frames = page.evaluate("window.__quadgsInstFrames") - f0
            page_frames = page.evaluate("window.__benchRaf") - r0
            elapsed_s = time.monotonic() - t0
            results["instruments_fps"] = frames / elapsed_s
            # The page's own animation frames: the ceiling any canvas on it can reach.
            results["page_fps"] = page_frames / elapsed_s
            kill_from_page(page)
            browser.close()
    finally:
        vehicle.close()
        dash.stop()
    (out / "bench_gs_pilot.json").write_text(json.dumps(results, indent=2))
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
