"""Does an analysis stall the dashboard's drawing? A 25 Hz loop (the dashboard's pusher rate)
timed while the analyzer runs in a thread of the same interpreter, and while it runs the way the
Analyze panel runs it (:class:`~groundstation.analyze_panel.AnalysisRunner`, a child process).

The baseline in the same run is the loop with nothing else running; each case reports the
loop's late frames (more than 2 periods late) and its longest gap, and the ratio of its
mean frame rate to the baseline's.

    .venv/bin/python benchmarks/bench_gs_analyze.py [--repeat N]
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

PERIOD_S = 1.0 / 25.0


def _loop(stop: threading.Event) -> np.ndarray:
    """Wake every PERIOD_S until ``stop``; the wake-up times [s]."""
    times = []
    next_s = time.monotonic()
    while not stop.is_set():
        now = time.monotonic()
        if now < next_s:
            time.sleep(next_s - now)
            continue
        times.append(now)
        # A frame's own Python work (about what one tab's push costs).
        np.interp(np.linspace(0, 1, 500), np.linspace(0, 1, 50), np.arange(50.0)).sum()
        next_s = max(next_s + PERIOD_S, now)
    return np.array(times)


def _timed(work) -> dict[str, float]:
    stop = threading.Event()
    out: dict[str, np.ndarray] = {}
    loop = threading.Thread(target=lambda: out.setdefault("t", _loop(stop)))
    loop.start()
    started = time.monotonic()
    work()
    elapsed = time.monotonic() - started
    stop.set()
    loop.join()
    gaps = np.diff(out["t"])
    return {
        "work_s": elapsed,
        "fps": len(gaps) / max(float(np.sum(gaps)), 1e-9),
        "late_frames": int(np.sum(gaps > 2 * PERIOD_S)),
        "longest_gap_s": float(gaps.max()) if len(gaps) else float("nan"),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=2, help="runs per case")
    args = parser.parse_args(argv)
    from quadgs.analyzer.core import analyze
    from quadgs.analyzer.scenarios import commands_for
    from quadgs.effects import parse_effects
    from quadgs.groundstation.analyze_panel import AnalysisRunner
    from quadgs.simulator.batch import simulate

    def schedule(t: float) -> tuple[float, float, float]:
        if t < 2.0 or t >= 58.0:
            return 0.0, 0.0, 0.0
        return (0.1, 0.0, 0.45) if 30.0 <= t < 32.0 else (0.0, 0.0, 0.4)

    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "flight.csv"
        flight = simulate(
            commands_for(schedule, 60.0),
            60.0,
            seed=3,
            effects=parse_effects(["mass:delta_kg=0.05"]),
        )
        flight.write_recording(rec)
        analyze(rec, closed_loop=False)  # warm the numba cache outside the timing
        runner = AnalysisRunner()
        cases = {
            "idle": lambda: time.sleep(5.0),
            "thread": lambda: analyze(rec, report_dir=Path(tmp) / "thread"),
            "child process": lambda: (
                runner.start(rec, Path(tmp) / "child"),
                runner.wait(120.0),
            ),
        }
        results: dict[str, list[dict[str, float]]] = {k: [] for k in cases}
        for _ in range(args.repeat):
            for name, work in cases.items():
                results[name].append(_timed(work))
        runner.close()
    base_fps = np.median([r["fps"] for r in results["idle"]])
    print(f"25 Hz loop beside a 60 s recording's analysis ({args.repeat} runs each, median):")
    for name, runs in results.items():
        fps = np.median([r["fps"] for r in runs])
        print(
            f"  {name:14s} work {np.median([r['work_s'] for r in runs]):5.1f} s  "
            f"loop {fps:5.1f} frames/s ({fps / base_fps:4.2f} of idle)  late frames "
            f"{np.median([r['late_frames'] for r in runs]):4.0f}  longest gap "
            f"{np.median([r['longest_gap_s'] for r in runs]) * 1e3:6.0f} ms"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
