"""How long ``analyze`` takes on a 160 s recording (target: under 60 s on the 2-core box).

The baseline in the same run is reading the recording (``read_recording``), so the ratio
says how much the analysis costs beyond parsing the file, whatever the machine's load.

    .venv/bin/python benchmarks/bench_analyzer_speed.py [--replay]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 60.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--replay", action="store_true", help="include the closed-loop replay")
    args = parser.parse_args(argv)
    from quadgs.analyzer.core import analyze
    from quadgs.analyzer.scenarios import commands_for, scenarios
    from quadgs.effects import parse_effects
    from quadgs.protocol.recording import read_recording
    from quadgs.simulator.batch import simulate

    scen = scenarios()["long_hover"]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "long_hover.csv"
        cmds = commands_for(scen.schedule, scen.duration_s)
        simulate(
            cmds, scen.duration_s, seed=7, effects=parse_effects(["battery_sag:rate_per_s=0.0002"])
        ).write_recording(path)
        t0 = time.perf_counter()
        read_recording(path)
        t_read = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = analyze(path, closed_loop=args.replay)
        t_analyze = time.perf_counter() - t0
    print(
        f"160 s recording: read {t_read:.2f} s, analyze {t_analyze:.1f} s "
        f"({t_analyze / t_read:.0f} x reading); verdict {result.verdict}; "
        f"target < {TARGET_S:.0f} s: {'met' if t_analyze < TARGET_S else 'MISSED'}"
    )
    return 0 if t_analyze < TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
