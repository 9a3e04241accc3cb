"""The instruments' frame rate, and what the page spends its frames on, plot rate by plot rate.

Run from the repository root::

    .venv/bin/python benchmarks/bench_gs_instruments.py --out /tmp/bench_instruments

One session in this process (``open_session``, as ``quadgs`` assembles it; the vehicle
hovers), one 1600x1000 tab of Debian's headless chromium (software WebGL), and windows of
``--window`` seconds taken in turn, ``--rounds`` times, with the plots redrawn at each rate of
``--plot-hz`` (0: never) and the 3D view's poses at each rate of ``--scene-hz`` (0: frozen).
Interleaving the rates in one run makes their ratios meaningful on a shared machine whose load
moves; the load average is recorded beside them. ``--adaptive off on`` compares the 3D view
always at the push rate with the rate adapted to the page (``scene_rate.py``; give it
``--settle 6`` seconds to adapt before each window), ``--instruments-hz 25 50`` the pusher's
tick (25 Hz was the push rate before the instruments got their own).

Per window:

- ``instruments_fps``: horizon canvas draws per second (``window.__quadgsInstFrames``);
- ``page_fps``: the page's animation frames per second (the ceiling of any drawing on it);
- ``sent_hz``: instrument frames the server sent to the tab per second;
- ``browser_cpu``: CPU seconds per second used by chromium (all processes this benchmark
  started: browser, renderer, GPU/SwiftShader) and ``frames_per_cpu_s``, the page's frames
  per CPU second it got: on a loaded machine the frame rate follows the CPU the browser is
  given, and this ratio is what a frame costs, whatever the load;
- from Chrome's own counters (DevTools ``Performance.getMetrics``), per second: layouts,
  style recalculations, and milliseconds of script, layout, style and task time: the DOM side
  of the page's work, against its frames.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.bench_gs_pilot import RAF_COUNTER, arm_and_climb, open_pad_page
from quadgs.cli.dashboard import add_arguments
from quadgs.groundstation import app as app_module
from quadgs.groundstation import view as view_module
from quadgs.groundstation.session import open_session
from tests.gs_support import VehicleObserver, free_port, kill_from_page

CHROME_COUNTS = ("LayoutCount", "RecalcStyleCount")
CHROME_SECONDS = ("ScriptDuration", "LayoutDuration", "RecalcStyleDuration", "TaskDuration")


def descendants_cpu_s(root: int) -> float:
    """User + system CPU time [s] of every live process below ``root`` (from /proc)."""
    children: dict[int, list[int]] = {}
    times: dict[int, float] = {}
    tick = os.sysconf("SC_CLK_TCK")
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # gone meanwhile
        pid = int(entry.name)
        children.setdefault(int(fields[1]), []).append(pid)
        times[pid] = (int(fields[11]) + int(fields[12])) / tick
    total, todo = 0.0, list(children.get(root, []))
    while todo:
        pid = todo.pop()
        total += times.get(pid, 0.0)
        todo.extend(children.get(pid, []))
    return total


def chrome_metrics(cdp) -> dict[str, float]:
    return {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}


def window(page, cdp, sent: list[int], seconds: float) -> dict[str, float]:
    """One measuring window: the page's and the server's counters over ``seconds`` [s]."""
    m0, f0, r0, s0 = (
        chrome_metrics(cdp),
        *page.evaluate("[window.__quadgsInstFrames, window.__benchRaf]"),
        sent[0],
    )
    c0 = descendants_cpu_s(os.getpid())
    t0 = time.monotonic()
    time.sleep(seconds)  # a measuring window: a fixed span by design
    m1, f1, r1, s1 = (
        chrome_metrics(cdp),
        *page.evaluate("[window.__quadgsInstFrames, window.__benchRaf]"),
        sent[0],
    )
    dt = time.monotonic() - t0
    cpu_s = descendants_cpu_s(os.getpid()) - c0
    row = {
        "browser_cpu": cpu_s / dt,
        "frames_per_cpu_s": (r1 - r0) / cpu_s if cpu_s > 0 else float("nan"),
        "instruments_fps": (f1 - f0) / dt,
        "page_fps": (r1 - r0) / dt,
        "sent_hz": (s1 - s0) / dt,
    }
    for name in CHROME_COUNTS:
        row[f"{name}_per_s"] = (m1[name] - m0[name]) / dt
    for name in CHROME_SECONDS:
        row[f"{name}_ms_per_s"] = (m1[name] - m0[name]) * 1e3 / dt
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="/tmp/bench_instruments", help="directory for the JSON")
    parser.add_argument("--window", type=float, default=8.0, help="one window [s]")
    parser.add_argument("--rounds", type=int, default=3, help="windows per plot rate")
    parser.add_argument(
        "--plot-hz", type=float, nargs="+", default=[25.0, 10.0, 0.0], help="plot rates [Hz]"
    )
    parser.add_argument(
        "--scene-hz",
        type=float,
        nargs="+",
        default=[25.0],
        help="3D view rates [Hz] to try with each plot rate (0: frozen; 25 is every push)",
    )
    parser.add_argument(
        "--adaptive",
        nargs="+",
        choices=("on", "off"),
        default=["on"],
        help="the 3D view's rate adapted to the page (scene_rate.py) or always the push rate",
    )
    parser.add_argument(
        "--instruments-hz",
        type=float,
        nargs="+",
        default=[50.0],
        help="the pusher's tick [Hz] (app.INSTRUMENTS_HZ; 25 was the push rate before)",
    )
    parser.add_argument("--settle", type=float, default=0.5, help="pause before each window [s]")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    session_parser = argparse.ArgumentParser()
    add_arguments(session_parser)
    session_args = session_parser.parse_args(
        ["--port", str(free_port()), "--sim-listen", f"tcp/127.0.0.1:{free_port()}"]
    )
    from playwright.sync_api import sync_playwright

    rows: list[dict[str, float]] = []
    load = [os.getloadavg()[0]]
    with open_session(session_args) as session:
        sent = [0]
        lock = threading.Lock()
        send_to = session.dashboard.pilot_socket.send_to

        def counting_send_to(tab_id, message):
            if "instruments" in message:
                with lock:
                    sent[0] += 1
            send_to(tab_id, message)

        session.dashboard.pilot_socket.send_to = counting_send_to
        scene_rate = [25.0]
        show = view_module.VehicleScene.show
        due: dict[int, float] = {}

        def rated_show(scene, latest):
            # The 3D view's poses at scene_rate (every push at 25 Hz), to price its frames.
            now = time.monotonic()
            if scene_rate[0] > 0 and now >= due.get(id(scene), 0.0):
                due[id(scene)] = now + 1.0 / scene_rate[0] - 1e-3
                show(scene, latest)

        view_module.VehicleScene.show = rated_show
        adapt = view_module.next_scene_hz
        adaptive = ["on"]

        def switched_next_scene_hz(scene_hz, sent_fps, drawn_fps, push_hz):
            if adaptive[0] == "off":
                return push_hz
            return adapt(scene_hz, sent_fps, drawn_fps, push_hz)

        view_module.next_scene_hz = switched_next_scene_hz
        vehicle = VehicleObserver(session.endpoint)
        try:
            vehicle.wait_line(lambda v: True, timeout_s=20.0)
            with sync_playwright() as p:
                browser, page = open_pad_page(p, session.dashboard.url)
                cdp = page.context.new_cdp_session(page)
                cdp.send("Performance.enable")
                arm_and_climb(page, vehicle)
                page.evaluate(RAF_COUNTER)
                plan = [
                    (hz, scene_hz, mode, tick_hz)
                    for _ in range(args.rounds)
                    for hz in args.plot_hz
                    for scene_hz in args.scene_hz
                    for mode in args.adaptive
                    for tick_hz in args.instruments_hz
                ]
                for hz, scene_hz, mode, tick_hz in tqdm(plan, desc="windows", unit="window"):
                    view_module.PLOT_HZ = hz if hz > 0 else 1e-9
                    scene_rate[0] = scene_hz
                    adaptive[0] = mode
                    app_module.INSTRUMENTS_HZ = tick_hz
                    # Let the previous rate's last redraw land (and the adaptation settle).
                    time.sleep(args.settle)
                    row = window(page, cdp, sent, args.window)
                    row["plot_hz"], row["scene_hz"], row["adaptive"] = hz, scene_hz, mode
                    row["instruments_hz"] = tick_hz
                    rows.append(row)
                    load.append(os.getloadavg()[0])
                kill_from_page(page)
                browser.close()
        finally:
            vehicle.close()
    gc.collect()
    settings = ("plot_hz", "scene_hz", "adaptive", "instruments_hz")
    keys = [k for k in rows[0] if k not in settings]

    def median(k: str, chosen: tuple) -> float:
        values = [r[k] for r in rows if tuple(r[s] for s in settings) == chosen]
        return round(float(np.median(values)), 1)

    by_rate = {
        f"plots {hz:g} Hz, 3D {scene_hz:g} Hz, adaptive {mode}, tick {tick:g} Hz": {
            k: median(k, (hz, scene_hz, mode, tick)) for k in keys
        }
        for hz in args.plot_hz
        for scene_hz in args.scene_hz
        for mode in args.adaptive
        for tick in args.instruments_hz
    }
    results = {
        "load_average_1min": [round(x, 1) for x in load],
        "cores": os.cpu_count(),
        "median_by_rates": by_rate,
        "windows": [
            {k: v if isinstance(v, str) else round(v, 2) for k, v in r.items()} for r in rows
        ],
    }
    (out / "bench_gs_instruments.json").write_text(json.dumps(results, indent=2))
    print(json.dumps({k: v for k, v in results.items() if k != "windows"}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
