"""How long ``analyze`` takes (target: under 60 s per 200 s flight on the 2-core box).

Without options: one 160 s recording; the baseline in the same run is reading it
(``read_recording``), so the ratio says how much the analysis costs beyond parsing the file,
whatever the machine's load.

With ``--multi N``: the first N flights of the evaluation's multi-effect set (3-7 effects,
90-200 s; ``--multi-seed`` as in benchmarks/eval_analyzer.py), each analysed in its own
process, so its CPU time and peak memory are its own. With ``--against DIR`` (a source tree
of another version, e.g. ``git archive main quadgs | tar -x -C DIR``) every flight is
analysed by both versions one after the other, so both see the same load; the table gives
wall and CPU time per 200 s of flight, peak memory, and whether the two results agree.

    .venv/bin/python benchmarks/bench_analyzer_speed.py [--replay]
    .venv/bin/python benchmarks/bench_analyzer_speed.py --multi 12 --multi-seed 500 \\
        [--against /tmp/quadgs_main]

With ``--recordings FILE...`` the given recordings are analysed instead of simulated ones
(the evaluation's saved flights, say: the same files for both versions, the times scaled by
each recording's length as the analysis reports it).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tqdm import tqdm

TARGET_S = 60.0
#: Flight length [s] the target is stated for.
PER_S = 200.0
#: Relative difference below which two results' numbers count as the same: a different BLAS
#: thread count changes the order of some sums (measured up to about 1e-9 on a chi-square).
SAME_REL = 1e-6

#: Runs one analysis in a child process: argv = source tree ('-' for this one), recording,
#: JSON out. Another tree's modules are put ahead of the editable install's finder.
_CHILD = """
import sys
root, path, out = sys.argv[1:4]
if root != "-":
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
    sys.path.insert(0, root)
import json, time
from quadgs.analyzer.core import analyze
t0, c0 = time.perf_counter(), time.process_time()
result = analyze(path, closed_loop=False)
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
with open(out, "w") as f:
    json.dump({"wall_s": wall, "cpu_s": cpu, "result": result.to_json()}, f, default=str)
"""


def _single(replay: bool) -> int:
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
        result = analyze(path, closed_loop=replay)
        t_analyze = time.perf_counter() - t0
    print(
        f"160 s recording: read {t_read:.2f} s, analyze {t_analyze:.1f} s "
        f"({t_analyze / t_read:.0f} x reading); verdict {result.verdict}; "
        f"target < {TARGET_S:.0f} s: {'met' if t_analyze < TARGET_S else 'MISSED'}"
    )
    return 0 if t_analyze < TARGET_S else 1


def _flights(n: int, seed: int, out_dir: Path) -> list[tuple[Path, float, int]]:
    """Simulate the multi set's first ``n`` flights: (path, duration [s], effect count)."""
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import eval_analyzer as ev

    from quadgs.effects import parse_effects
    from quadgs.simulator.batch import simulate
    from quadgs.simulator.scripts import random_script

    out = []
    for job in tqdm(ev.multi_plan(n, seed), desc="simulating", unit="flight"):
        script = random_script(np.random.default_rng(int(job["script_seed"])))  # type: ignore[call-overload]
        heading = float(job["heading_deg"])  # type: ignore[arg-type]
        effects, _ = ev.flyable_effects(job, script, heading)
        path = out_dir / f"multi_{job['index']}_{job['seed']}.csv"
        simulate(
            script.commands(),
            script.duration_s,
            seed=int(job["seed"]),  # type: ignore[call-overload]
            effects=parse_effects(effects),
            heading_deg=heading,
        ).write_recording(path)
        out.append((path, float(script.duration_s), len(effects)))
    return out


def _run(root: str, path: Path, out: Path) -> tuple[float, float, float, dict]:
    """Wall and CPU time [s] of one analysis (imports left out), the process's peak resident
    memory [MB] and the result."""
    proc = subprocess.Popen([sys.executable, "-c", _CHILD, root, str(path), str(out)])
    _, status, usage = os.wait4(proc.pid, 0)
    if status != 0:
        raise RuntimeError(f"{path.name}: the analysis by {root} failed (status {status})")
    done = json.loads(out.read_text())
    return done["wall_s"], done["cpu_s"], usage.ru_maxrss / 1024.0, done["result"]


def _largest_difference(a: object, b: object) -> float:
    """Largest relative difference between two results' numbers (inf: they differ in kind)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return float("inf")
        return max((_largest_difference(a[k], b[k]) for k in a), default=0.0)
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return float("inf")
        return max((_largest_difference(x, y) for x, y in zip(a, b, strict=True)), default=0.0)
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) / max(abs(a), abs(b), 1e-300)
    return 0.0 if a == b else float("inf")


def _multi(n: int, seed: int, against: str | None, recordings: list[str] | None = None) -> int:
    versions = [("this", "-")] + ([("against", against)] if against else [])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        if recordings:
            flights: list[tuple[Path, float | None, object]] = [
                (Path(r), None, "?") for r in recordings
            ]
        else:
            flights = list(_flights(n, seed, Path(tmp)))
        for path, length_s, count in tqdm(flights, desc="analysing", unit="flight"):
            row: dict[str, object] = {"flight": path.stem, "s": length_s, "effects": count}
            results = {}
            for name, root in versions:
                out = Path(tmp) / f"{path.stem}_{name}.json"
                wall, cpu, peak, results[name] = _run(root, path, out)
                duration_s = length_s or float(results[name]["duration_s"])
                row["s"] = duration_s
                row[name] = (wall * PER_S / duration_s, cpu * PER_S / duration_s, peak)
            if against:
                row["diff"] = _largest_difference(results["this"], results["against"])
            rows.append(row)
            tqdm.write(_line(row, bool(against)))
    what = f"{len(rows)} recordings" if recordings else f"{n} multi flights, seed {seed}"
    print(f"\nper {PER_S:.0f} s of flight (wall, CPU), peak memory; {what}")
    for name, _ in versions:
        walls = [r[name][0] for r in rows]  # type: ignore[index]
        cpus = [r[name][1] for r in rows]  # type: ignore[index]
        peaks = [r[name][2] for r in rows]  # type: ignore[index]
        print(
            f"{name:>8}: wall median {statistics.median(walls):.1f} s, worst {max(walls):.1f} s;"
            f" CPU median {statistics.median(cpus):.1f} s, worst {max(cpus):.1f} s;"
            f" peak median {statistics.median(peaks):.0f} MB, worst {max(peaks):.0f} MB"
        )
    if against:
        same = sum(float(r["diff"]) < SAME_REL for r in rows)  # type: ignore[arg-type]
        print(f"results the same (numbers within {SAME_REL:g}): {same} of {len(rows)}")
    worst = max(r["this"][0] for r in rows)  # type: ignore[index]
    print(f"target < {TARGET_S:.0f} s per {PER_S:.0f} s: {'met' if worst < TARGET_S else 'MISSED'}")
    return 0 if worst < TARGET_S else 1


def _line(row: dict[str, object], against: bool) -> str:
    wall, cpu, peak = row["this"]  # type: ignore[misc]
    text = (
        f"{row['flight']:>18} ({row['s']:.0f} s, {row['effects']} effects): "
        f"{wall:6.1f} s wall, {cpu:6.1f} s CPU, {peak:5.0f} MB"
    )
    if against:
        wall0, cpu0, peak0 = row["against"]  # type: ignore[misc]
        text += (
            f" | against {wall0:6.1f} s wall, {cpu0:6.1f} s CPU, {peak0:5.0f} MB;"
            f" largest difference {float(row['diff']):.1e}"  # type: ignore[arg-type]
        )
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--replay", action="store_true", help="include the closed-loop replay")
    parser.add_argument("--multi", type=int, help="flights of the multi-effect set")
    parser.add_argument("--multi-seed", type=int, default=500, help="first flight's seed")
    parser.add_argument("--against", help="source tree of the version to compare with")
    parser.add_argument(
        "--recordings", nargs="+", metavar="FILE", help="analyse these recordings instead"
    )
    args = parser.parse_args(argv)
    if args.recordings:
        missing = [r for r in args.recordings if not Path(r).is_file()]
        if missing:
            parser.error(f"--recordings: no such file: {missing[0]}")
        return _multi(0, args.multi_seed, args.against, args.recordings)
    if args.multi:
        return _multi(args.multi, args.multi_seed, args.against)
    return _single(args.replay)


if __name__ == "__main__":
    sys.exit(main())
