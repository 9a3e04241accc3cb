"""``quadgs simulate``: fly a command script in batch and write a recording (CLI.md).

``t`` in the script is seconds since power-on (the firmware boots first: ``v2`` 0.5 s,
``thesis`` 65 s). A ``v2`` flight is sent the full telemetry profile at t = 0 unless
``--profile basic``; the thesis firmware only sends the basic line.

``--sweep SPEC`` flies every flight of a sweep file (:mod:`quadgs.runner.sweep`) on all cores,
or on a Dask cluster with ``--cluster``, into one Parquet table; exit 3 when flights failed
(each is a row with its error, after one retry).
"""

from __future__ import annotations

import argparse
import sys
import time

from quadgs.simulator.batch import PROFILES, SimulationError, simulate, tick_count
from quadgs.simulator.calibration import add_calibration_argument, twin_effects
from quadgs.simulator.effects import add_effect_arguments
from quadgs.simulator.firmware import FIRMWARES

#: Show a progress bar when the flight has more ticks than this (about 2 s of work).
PROGRESS_MIN_TICKS = 150_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``quadgs simulate``."""
    parser.add_argument(
        "--commands",
        metavar="CMDS.csv",
        help="command script: header t,var,value; t in seconds since power-on",
    )
    parser.add_argument("--duration", type=float, metavar="S", help="seconds from power-on")
    parser.add_argument(
        "--out",
        required=True,
        metavar="REC.csv",
        help="recording to write (with --sweep: the Parquet table of every flight's outcome)",
    )
    parser.add_argument(
        "--sweep", metavar="SPEC", help="a sweep file (TOML or JSON): scripts x seeds x effects"
    )
    parser.add_argument(
        "--record-dir", metavar="DIR", help="with --sweep: also write each flight's recording"
    )
    parser.add_argument(
        "--cluster", metavar="tcp://SCHEDULER", help="with --sweep: run on a Dask cluster"
    )
    parser.add_argument(
        "--processes",
        type=int,
        metavar="N",
        help="with --sweep: local worker processes (default: every core)",
    )
    parser.add_argument("--firmware", choices=FIRMWARES, default="v2")
    add_effect_arguments(parser)
    add_calibration_argument(parser)
    parser.add_argument("--truth", action="store_true", help="add the true_ columns")
    parser.add_argument(
        "--profile", choices=PROFILES, default="full", help="v2 telemetry profile (default full)"
    )


def run(args: argparse.Namespace) -> int:
    """Fly and write the recording (or the sweep's table); returns the exit code."""
    if args.sweep is not None:
        return _run_sweep(args)
    for flag, value in (("--commands", args.commands), ("--duration", args.duration)):
        if value is None:
            raise SimulationError(f"{flag} is needed (or --sweep SPEC)")
    for flag in ("record_dir", "cluster", "processes"):
        if getattr(args, flag) is not None:
            raise SimulationError(f"--{flag.replace('_', '-')} goes with --sweep only")
    effects = twin_effects(args, args.firmware)
    total = tick_count(args.duration, args.firmware) if args.duration > 0 else 0
    started = time.perf_counter()
    bar = None
    if total > PROGRESS_MIN_TICKS:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="tick", desc="simulate", disable=None)
    try:
        result = simulate(
            args.commands,
            args.duration,
            firmware=args.firmware,
            effects=effects,
            seed=args.seed,
            truth=args.truth,
            profile=args.profile,
            progress=None if bar is None else bar.update,
        )
    finally:
        if bar is not None:
            bar.close()
    rows = result.write_recording(args.out)
    elapsed = time.perf_counter() - started
    print(
        f"{args.out}: {rows} rows, {result.t_s.size} ticks of {args.firmware} "
        f"({args.duration:g} s from power-on) in {elapsed:.2f} s",
        file=sys.stderr,
    )
    return 0


def _run_sweep(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tqdm import tqdm

    from quadgs.runner.executor import run_tasks
    from quadgs.runner.flights import SweepTable, fly
    from quadgs.runner.sweep import read_sweep

    for flag in ("commands", "duration", "effect"):
        if getattr(args, flag):
            raise SimulationError(f"--{flag} comes from the sweep file with --sweep")
    if getattr(args, "calibration", None) is not None:
        raise SimulationError("--calibration does not go with --sweep (give effects in the file)")
    if args.processes is not None and args.processes < 1:
        raise SimulationError(f"--processes must be at least 1, got {args.processes}")
    out = Path(args.out)
    if out.is_dir() or not out.parent.is_dir():
        raise SimulationError(f"{out}: not a file in an existing directory")
    sweep = read_sweep(args.sweep, args.record_dir)
    started = time.perf_counter()
    where = args.cluster or f"{args.processes or 'all'} local processes"
    with (
        SweepTable(out, sweep) as table,
        tqdm(total=len(sweep.flights), unit="flight", desc=f"sweep on {where}") as bar,
    ):
        for outcome in run_tasks(
            fly, sweep.flights, cluster=args.cluster, processes=args.processes
        ):
            table.add(outcome)
            bar.update()
            if not outcome.ok:
                bar.write(
                    f"flight {outcome.task.flight} failed after {outcome.attempts} attempts: "
                    f"{outcome.error}",
                    file=sys.stderr,
                )
    elapsed = time.perf_counter() - started
    failed = len(table.failed)
    print(
        f"{out}: {len(sweep.flights)} flights ({failed} failed) in {elapsed:.1f} s",
        file=sys.stderr,
    )
    return 3 if failed else 0
