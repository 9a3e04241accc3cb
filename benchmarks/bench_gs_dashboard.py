"""Dashboard benchmarks: click-to-motors-off, telemetry-to-screen, server CPU per tab.

Run from the repository root::

    .venv/bin/python benchmarks/bench_gs_dashboard.py --out /tmp/bench_gs

It starts the real ``quadgs`` (built-in simulated vehicle) on free ports, drives it from
Debian's headless chromium and judges the vehicle through an independent zenoh session.

- click-to-motors-off: from the KILL button's ``pointerdown`` (the page's clock) to the
  first telemetry line with ``armed = 0`` and all PWM 0 received by the observer (the same
  machine's wall clock); alone and in the race of a second input within 50 ms.
- telemetry-to-screen: a page script records, for each change of the readout above the
  plots, the next animation frame's time minus the station's receive time of that row
  (``data-rx``); also how many updates per second reached the page.
- server CPU: the ``quadgs`` process's CPU share (``/proc``) over a window with 0, 1 and 3
  tabs open while the vehicle hovers at 50 Hz telemetry; the 0-tab run (vehicle, station,
  zenoh) is the baseline of the same run, so the page's own cost is the difference.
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
    open_dashboard_page,
    press,
    set_height,
    slider,
    start_dashboard,
)

LATENCY_SCRIPT = """() => {
    window.__lat = []; window.__updates = 0;
    const el = document.getElementById('quadgs-readout').parentElement;
    new MutationObserver(() => {
        const r = document.getElementById('quadgs-readout');
        const rx = r && parseFloat(r.dataset.rx);
        window.__updates += 1;
        if (!isNaN(rx)) requestAnimationFrame(() => window.__lat.push(Date.now() / 1000 - rx));
    }).observe(el, {subtree: true, childList: true, characterData: true, attributes: true});
}"""


def arm_and_hover(page, vehicle: VehicleObserver, height_m: float = 0.4) -> None:
    set_height(page, 0.0)
    time.sleep(0.3)
    press(page, "ARM (height stick down)")
    if vehicle.wait_line(lambda v: v["armed"] == 1, timeout_s=5.0) is None:
        raise RuntimeError("ARM did not arm the vehicle")
    set_height(page, height_m)
    if vehicle.wait_line(lambda v: v["pwm1"] > 1100, timeout_s=5.0) is None:
        raise RuntimeError("the motors did not start")


def kill_latency(page, vehicle: VehicleObserver, race: bool) -> float:
    arm_and_hover(page, vehicle)
    if race:
        slider(page, "Roll [deg]").focus()
        clicked_s = page.evaluate(
            """() => {
                const thumb = document.activeElement;
                document.getElementById('quadgs-kill')
                    .dispatchEvent(new PointerEvent('pointerdown', {bubbles: true}));
                thumb.dispatchEvent(
                    new KeyboardEvent('keydown', {key: 'ArrowRight', bubbles: true}));
                return window.__quadgsKill / 1000;
            }"""
        )
    else:
        clicked_s = kill_from_page(page)
    line = vehicle.wait_line(motors_stopped, timeout_s=3.0, after_s=clicked_s)
    if line is None:
        raise RuntimeError("KILL did not stop the motors")
    return line.wall_s - clicked_s


def cpu_share(dash, window_s: float) -> float:
    c0, t0 = dash.cpu_s(), time.monotonic()
    time.sleep(window_s)
    return (dash.cpu_s() - c0) / (time.monotonic() - t0)


def summary(values: list[float]) -> dict[str, object]:
    a = np.asarray(values)
    return {
        "n": len(a),
        "values_ms": [round(float(v) * 1e3, 1) for v in a],
        "p50_ms": float(np.percentile(a, 50) * 1e3),
        "p95_ms": float(np.percentile(a, 95) * 1e3),
        "max_ms": float(a.max() * 1e3),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="/tmp/bench_gs", help="directory for JSON and PNG")
    parser.add_argument("--kills", type=int, default=10, help="KILL trials per case")
    parser.add_argument("--window", type=float, default=10.0, help="CPU window [s]")
    parser.add_argument(
        "--viewport",
        default="1600x1000",
        help="the measured tab's size WxH (software WebGL costs CPU per pixel)",
    )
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
            browser = launch_chromium(p)
            baseline = cpu_share(dash, args.window)
            width, height = (int(v) for v in args.viewport.split("x"))
            page = open_dashboard_page(browser, dash.url, size=(width, height))
            for race in (False, True):
                name = "kill_race" if race else "kill_alone"
                trials = [
                    kill_latency(page, vehicle, race)
                    for _ in tqdm(range(args.kills), desc=name, unit="kill")
                ]
                results[name] = summary(trials)
            arm_and_hover(page, vehicle)
            page.evaluate(LATENCY_SCRIPT)
            one_tab = cpu_share(dash, args.window)
            latencies = page.evaluate("window.__lat")
            updates = page.evaluate("window.__updates")
            results["telemetry_to_screen"] = {
                **summary(latencies),
                "updates_per_s": updates / args.window,
            }
            watchers = [
                open_dashboard_page(browser, dash.url, size=(width, height)) for _ in range(2)
            ]
            time.sleep(2.0)
            three_tabs = cpu_share(dash, args.window)
            for tab in watchers:
                tab.close()
            kill_from_page(page)
            browser.close()
        results["viewport"] = args.viewport
        results["cpu"] = {
            "baseline_0_tabs": baseline,
            "one_tab": one_tab,
            "three_tabs": three_tabs,
            "page_cost_one_tab": one_tab - baseline,
            "page_cost_three_tabs": three_tabs - baseline,
            "three_over_one_page_cost": (three_tabs - baseline) / max(one_tab - baseline, 1e-9),
        }
    finally:
        vehicle.close()
        dash.stop()
    (out / "bench_gs_dashboard.json").write_text(json.dumps(results, indent=2))
    print(json.dumps(results, indent=2))
    plot(results, out / "bench_gs_dashboard.png")
    return 0


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    names = ["kill_alone", "kill_race", "telemetry_to_screen"]
    labels = ["KILL click ->\nmotors off", "KILL + input\n<50 ms later", "telemetry ->\nscreen"]
    p50 = [results[n]["p50_ms"] for n in names]
    p95 = [results[n]["p95_ms"] for n in names]
    x = np.arange(len(names))
    ax1.bar(x - 0.2, p50, 0.4, label="p50")
    ax1.bar(x + 0.2, p95, 0.4, label="p95")
    ax1.axhline(200, color="r", ls="--", lw=1, label="KILL budget 200 ms")
    ax1.set_xticks(x, labels)
    ax1.set_ylabel("ms")
    ax1.legend()
    ax1.set_title("Latency")
    cpu = results["cpu"]
    ax2.bar(
        ["0 tabs\n(vehicle+station)", "1 tab", "3 tabs"],
        [100 * cpu["baseline_0_tabs"], 100 * cpu["one_tab"], 100 * cpu["three_tabs"]],
    )
    ax2.set_ylabel("% of one core")
    ax2.set_title(f"quadgs process CPU, 50 Hz telemetry ({results['viewport']} tabs)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
