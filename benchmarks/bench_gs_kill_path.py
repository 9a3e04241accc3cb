"""Where a KILL's time goes: the page's press to all motors at 0, stage by stage.

Run from the repository root::

    .venv/bin/python benchmarks/bench_gs_kill_path.py --out /tmp/bench_kill_path

Unlike ``bench_gs_pilot.py`` (the real ``quadgs`` as a child process, judged from outside),
this runs the same session in this process (``open_session``, as ``quadgs`` assembles it) so
that each stage can be timed where it happens, on one wall clock:

- ``press``: the KILL button's ``pointerdown`` handler on the page (``window.__quadgsKill``);
- ``server``: the first ``Station.kill()`` call, and on which thread (the pilot socket's or
  viser's hotkey pool);
- ``uplink``: the built-in vehicle receives the KILL packet (its zenoh subscriber);
- ``stopped``: the end of the vehicle's first tick whose telemetry shows ``armed = 0`` and all
  PWM at 0 (then published on zenoh).

Alongside: how late the vehicle's ticks started (its real-time loop shares this process with
the page's pusher) and how long each tab's redraw took, in wall and in CPU time. The page is
driven by Debian's headless chromium with the tests' stand-in gamepad; the vehicle climbs
before each press.
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import threading
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.bench_gs_pilot import arm_and_climb, open_pad_page, press_button
from quadgs.cli.dashboard import add_arguments
from quadgs.groundstation import app as app_module
from quadgs.groundstation import view as view_module
from quadgs.groundstation.session import open_session
from quadgs.protocol.downlink import FullTelemetry, TelemetryDecoder
from quadgs.protocol.uplink import MOTORS_KILL, Var, encode
from quadgs.simulator.service import VehicleService
from tests.gs_support import free_port, kill_from_page, motors_stopped


class KillProbe:
    """Timestamps of one KILL at each stage (wall clock [s]), filled by the hooks."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.armed = False
        self.stages: dict[str, float] = {}
        self.server_thread = ""

    def reset(self) -> None:
        with self.lock:
            self.armed, self.stages, self.server_thread = True, {}, ""

    def mark(self, stage: str, thread: str = "") -> None:
        now = time.time()
        with self.lock:
            if self.armed and stage not in self.stages:
                self.stages[stage] = now
                if stage == "server":
                    self.server_thread = thread


def hook(
    service: VehicleService, station, probe: KillProbe, push_s: list[tuple[float, float]]
) -> None:
    """Wrap the vehicle's receive and step, the station's kill and the tabs' redraw."""
    kill_bytes = encode(Var.MOTORS, MOTORS_KILL)
    vehicle = service.vehicle
    receive, step = vehicle.receive, vehicle.step
    decoder = TelemetryDecoder()

    def receive_hooked(data: bytes):
        if kill_bytes in bytes(data):
            probe.mark("uplink")
        return receive(data)

    def step_hooked():
        downlink, truth = step()
        if downlink and "uplink" in probe.stages:
            for item in decoder.feed(downlink):
                if isinstance(item, FullTelemetry) and motors_stopped(item.values):
                    probe.mark("stopped")
        elif downlink:
            decoder.feed(downlink)
        return downlink, truth

    vehicle.receive, vehicle.step = receive_hooked, step_hooked
    kill = station.kill

    def kill_hooked():
        probe.mark("server", threading.current_thread().name)
        return kill()

    station.kill = kill_hooked
    push = view_module.TabView.push

    def push_timed(self, now_s):
        t0, c0 = time.perf_counter(), time.thread_time()
        push(self, now_s)
        push_s.append((time.perf_counter() - t0, time.thread_time() - c0))

    view_module.TabView.push = push_timed


def stats_ms(values) -> dict[str, float]:
    a = np.asarray(values, dtype=float) * 1e3
    if not len(a):
        return {}
    return {
        "p50": round(float(np.percentile(a, 50)), 1),
        "p90": round(float(np.percentile(a, 90)), 1),
        "max": round(float(a.max()), 1),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="/tmp/bench_kill_path", help="directory for the JSON")
    parser.add_argument("--kills", type=int, default=20, help="KILL presses per source")
    parser.add_argument(
        "--source",
        choices=("button", "pad", "both"),
        default="both",
        help="the page's KILL button, the stand-in pad's KILL button, or both in turn",
    )
    parser.add_argument(
        "--instruments-hz",
        type=float,
        default=app_module.INSTRUMENTS_HZ,
        help="the pusher's tick [Hz] (25 was the push rate before the instruments had their own)",
    )
    parser.add_argument(
        "--gc-freeze",
        action="store_true",
        help="gc.freeze() once the session runs (a full collection then skips its objects)",
    )
    args = parser.parse_args()
    app_module.INSTRUMENTS_HZ = args.instruments_hz
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    session_parser = argparse.ArgumentParser()
    add_arguments(session_parser)
    session_args = session_parser.parse_args(
        ["--port", str(free_port()), "--sim-listen", f"tcp/127.0.0.1:{free_port()}"]
    )
    from playwright.sync_api import sync_playwright

    from tests.gs_support import VehicleObserver

    probe = KillProbe()
    push_s: list[tuple[float, float]] = []
    trials: list[dict[str, object]] = []
    with open_session(session_args) as session:
        (service,) = [o for o in gc.get_objects() if isinstance(o, VehicleService)]
        hook(service, session.station, probe, push_s)
        if args.gc_freeze:
            gc.freeze()
        vehicle = VehicleObserver(session.endpoint)
        try:
            vehicle.wait_line(lambda v: True, timeout_s=20.0)
            with sync_playwright() as p:
                browser, page = open_pad_page(p, session.dashboard.url)
                sources = ("button", "pad") if args.source == "both" else (args.source,)
                plan = [s for _ in range(args.kills) for s in sources]
                for source in tqdm(plan, desc="kill", unit="kill"):
                    arm_and_climb(page, vehicle)
                    lateness_before = len(service.lateness_s())
                    probe.reset()
                    pressed_s = (
                        kill_from_page(page) if source == "button" else press_button(page, 1)
                    )
                    if vehicle.wait_line(motors_stopped, 3.0, after_s=pressed_s) is None:
                        raise RuntimeError("KILL did not stop the motors")
                    with probe.lock:
                        probe.armed = False
                        stages = dict(probe.stages)
                    late = service.lateness_s()[lateness_before - 1 :]
                    trials.append(
                        {
                            "source": source,
                            "press_to_server_ms": (stages["server"] - pressed_s) * 1e3,
                            "server_to_uplink_ms": (stages["uplink"] - stages["server"]) * 1e3,
                            "uplink_to_stopped_ms": (stages["stopped"] - stages["uplink"]) * 1e3,
                            "press_to_stopped_ms": (stages["stopped"] - pressed_s) * 1e3,
                            "server_thread": probe.server_thread,
                            "tick_late_max_ms": float(np.max(late, initial=0.0) * 1e3),
                        }
                    )
                browser.close()
        finally:
            vehicle.close()
    keys = [k for k in trials[0] if k.endswith("_ms")]
    by_source = {
        source: {k: stats_ms([t[k] / 1e3 for t in trials if t["source"] == source]) for k in keys}
        for source in sorted({str(t["source"]) for t in trials})
    }
    results = {
        "gc_freeze": args.gc_freeze,
        "gc_collections": [g["collections"] for g in gc.get_stats()],
        "kills": len(trials),
        "stages": by_source,
        "server_threads": sorted({str(t["server_thread"]) for t in trials}),
        # Wall time of one tab's redraw, and the CPU time its thread used in it: a long
        # redraw with little CPU waited (for the GIL, or for a core on a loaded machine).
        "tab_redraw": stats_ms([w for w, _ in push_s]),
        "tab_redraw_cpu": stats_ms([c for _, c in push_s]),
        "trials": [
            {k: round(v, 1) if isinstance(v, float) else v for k, v in t.items()} for t in trials
        ],
    }
    (out / "bench_gs_kill_path.json").write_text(json.dumps(results, indent=2))
    print(json.dumps({k: v for k, v in results.items() if k != "trials"}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
