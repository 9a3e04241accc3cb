"""``quadgs simulate``: fly a command script in batch and write a recording (CLI.md).

``t`` in the script is seconds since power-on (the firmware boots first: ``v2`` 0.5 s,
``thesis`` 65 s). A ``v2`` flight is sent the full telemetry profile at t = 0 unless
``--profile basic``; the thesis firmware only sends the basic line.
"""

from __future__ import annotations

import argparse
import sys
import time

from quadgs.simulator.batch import PROFILES, simulate, tick_count
from quadgs.simulator.calibration import add_calibration_argument, twin_effects
from quadgs.simulator.effects import add_effect_arguments
from quadgs.simulator.firmware import FIRMWARES

#: Show a progress bar when the flight has more ticks than this (about 2 s of work).
PROGRESS_MIN_TICKS = 150_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``quadgs simulate``."""
    parser.add_argument(
        "--commands",
        required=True,
        metavar="CMDS.csv",
        help="command script: header t,var,value; t in seconds since power-on",
    )
    parser.add_argument(
        "--duration", required=True, type=float, metavar="S", help="seconds from power-on"
    )
    parser.add_argument("--out", required=True, metavar="REC.csv", help="recording to write")
    parser.add_argument("--firmware", choices=FIRMWARES, default="v2")
    add_effect_arguments(parser)
    add_calibration_argument(parser)
    parser.add_argument("--truth", action="store_true", help="add the true_ columns")
    parser.add_argument(
        "--profile", choices=PROFILES, default="full", help="v2 telemetry profile (default full)"
    )


def run(args: argparse.Namespace) -> int:
    """Fly and write the recording; returns the exit code."""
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
