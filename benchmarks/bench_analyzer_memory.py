"""Peak memory and time of ``quadgs analyze`` against file size (1, 10, 100, 200 MB).

Each file is one simulated flight, lengthened for the larger sizes by repeating its rows
with time running on (a longer recording of the same flying). The analyzer refuses a
recording longer than ``analyzer.limits.MAX_FLIGHT_S`` at the first row past it, and a bad
line where it is; both without reading further. Each run is its own ``quadgs analyze``
process, so its peak resident memory is its own (``os.wait4``). Target: under 1 GB at 200 MB.

    .venv/bin/python benchmarks/bench_analyzer_memory.py [--sizes 1 10 100 200] [--replay]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tqdm import tqdm

TARGET_MB = 1000.0
#: The flight: 190 s of hover with battery sag (about 1 MB of telemetry).
FLIGHT_S = 190.0
BAD_LINE = 1487


def _flight(path: Path) -> None:
    from quadgs.analyzer.scenarios import _flight as schedule_of
    from quadgs.analyzer.scenarios import _hover, commands_for
    from quadgs.effects import parse_effects
    from quadgs.simulator.batch import simulate

    schedule = schedule_of(2.0, FLIGHT_S - 5.0, _hover(0.5))
    result = simulate(
        commands_for(schedule, FLIGHT_S),
        FLIGHT_S,
        seed=7,
        effects=parse_effects(["battery_sag:rate_per_s=2e-4"]),
    )
    result.write_recording(path)


def _grow(source: Path, target: Path, size_mb: float, bad_line: int | None = None) -> int:
    """Write ``source``'s rows again and again (time running on) until ``size_mb``."""
    lines = source.read_text().splitlines(keepends=True)
    h = next(i for i, s in enumerate(lines) if not s.startswith("#"))
    head, rows = lines[: h + 1], lines[h + 1 :]
    t_col = head[-1].strip().split(",").index("t_ms")
    period_ms = len(rows) * 20
    written = 0
    number = len(head)
    with open(target, "w") as out:
        out.writelines(head)
        lap = 0
        while written < size_mb * 1e6:
            chunk = []
            for row in rows:
                number += 1
                cells = row.rstrip("\n").split(",")
                cells[t_col] = str(int(cells[t_col]) + lap * period_ms)
                if number == bad_line:
                    cells[t_col] = "0"
                chunk.append(",".join(cells) + "\n")
            text = "".join(chunk)
            out.write(text)
            written += len(text)
            lap += 1
    return number


def _analyze(path: Path, replay: bool) -> tuple[float, float, str]:
    """Wall time [s], peak resident memory [MB] and the last line of the analyzer's output."""
    cmd = [sys.executable, "-m", "quadgs.cli", "analyze", str(path), "--json", f"{path}.json"]
    if not replay:
        cmd.append("--no-replay")
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert proc.stdout is not None
    output = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    elapsed = time.perf_counter() - t0
    last = [s for s in output.splitlines() if s.strip()][-1:] or [f"exit {status}"]
    return elapsed, usage.ru_maxrss / 1024.0, last[0][:110]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=float, nargs="+", default=[1, 10, 100, 200])
    parser.add_argument("--replay", action="store_true", help="include the closed-loop replay")
    args = parser.parse_args(argv)
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        flight = Path(tmp) / "flight.csv"
        _flight(flight)
        cases = [(f"{mb:g} MB", mb, None) for mb in args.sizes]
        cases.append((f"{max(args.sizes):g} MB, bad line {BAD_LINE}", max(args.sizes), BAD_LINE))
        for label, mb, bad in tqdm(cases, desc="sizes", unit="file"):
            path = Path(tmp) / f"rec_{label.replace(' ', '_').replace(',', '')}.csv"
            if mb <= 1.0 and bad is None:
                path.write_bytes(flight.read_bytes())
            else:
                _grow(flight, path, mb, bad)
            size = path.stat().st_size / 1e6
            elapsed, peak_mb, last = _analyze(path, args.replay)
            worst = max(worst, peak_mb)
            tqdm.write(
                f"{label:>24}: {size:6.1f} MB file, {elapsed:6.1f} s, peak {peak_mb:6.0f} MB"
            )
            tqdm.write(f"{'':>24}  {last}")
            path.unlink()
    verdict = "met" if worst < TARGET_MB else "MISSED"
    print(f"largest peak {worst:.0f} MB; target < {TARGET_MB:.0f} MB: {verdict}")
    return 0 if worst < TARGET_MB else 1


if __name__ == "__main__":
    sys.exit(main())
