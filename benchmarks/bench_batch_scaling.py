"""Batch scaling: the same flights on 1 and 2 local processes, and on a local Dask cluster.

    .venv/bin/python benchmarks/bench_batch_scaling.py [--flights 200] [--duration 120]

Every configuration flies the same flights (the shipped hover script, seeds 0..N-1) through
:func:`quadgs.runner.executor.run_tasks`. Figures are ratios within one run (the machine is
shared): the 2-process speed-up over 1 process, and the wall time per flight of a Dask cluster
(scheduler + 2 worker processes on 127.0.0.1) against the local pool of 2. Each configuration
is warmed first (worker start-up and numba's cached kernels load once per worker), so the
figures are the steady cost per flight, with start-up printed apart.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from quadgs.runner.executor import run_tasks
from quadgs.runner.flights import fly
from quadgs.runner.sweep import SweepFlight
from quadgs.simulator.commands import read_commands

HOVER = Path(__file__).resolve().parents[1] / "quadgs" / "simulator" / "examples" / "v2_hover.csv"


def _flights(n: int, duration_s: float) -> list[SweepFlight]:
    script = read_commands(HOVER)
    return [SweepFlight(i, str(HOVER), script, duration_s, "v2", i, ()) for i in range(n)]


def _timed(label: str, tasks: list[SweepFlight], **where: object) -> float:
    started = time.perf_counter()
    outcomes = list(run_tasks(fly, tasks, **where))
    wall = time.perf_counter() - started
    assert all(o.ok for o in outcomes), [o.error for o in outcomes if not o.ok]
    print(f"  {label:<28} {wall:7.2f} s  {wall / len(tasks) * 1000:7.0f} ms/flight")
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=200)
    parser.add_argument("--duration", type=float, default=120.0)
    args = parser.parse_args()
    tasks = _flights(args.flights, args.duration)
    print(f"{args.flights} flights of {args.duration:g} s; load average {os.getloadavg()[0]:.1f}")
    fly(tasks[0])  # compile or load the kernels in this process
    one = _timed("1 process (in this one)", tasks, processes=1)
    started = time.perf_counter()
    _timed("2 processes, cold", tasks[:2], processes=2)
    print(f"  (pool start-up and first flights: {time.perf_counter() - started:.1f} s)")
    two = _timed("2 processes", tasks, processes=2)
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=50,
    ) as cluster:
        address = cluster.scheduler_address
        _timed("dask, warm-up", tasks[:2], cluster=address)
        dask = _timed("dask, 2 workers", tasks, cluster=address)
    print(f"speed-up 2 processes / 1: {one / two:.2f}x (target 1.8x)")
    print(f"dask / local pool, per flight: {dask / two:.2f}x")
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
