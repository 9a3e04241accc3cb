"""``quadgs analyze REC.csv --json OUT.json [--report DIR]`` (RECORDING.md).

``REC.csv`` may also be a hardware log of another flight stack (PX4 ULog, ArduPilot
DataFlash binary or text, bracket-prefixed tables; plain or gzip), chosen by its content:
docs/flight-table.md.
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The analyzer's flags."""
    parser.add_argument(
        "recording",
        help="the recording (quadrec/1 CSV, full profile) or a PX4, ArduPilot or research-stack "
        "log (docs/flight-table.md)",
    )
    parser.add_argument("--json", metavar="OUT.json", help="write the analysis as JSON here")
    parser.add_argument("--report", metavar="DIR", help="write PNG plots into this directory")
    parser.add_argument(
        "--reference",
        metavar="REF",
        help="for a log of another flight stack: a flight of the same vehicle to identify its "
        "nominal model from (docs/analyzer-foreign.md)",
    )
    parser.add_argument(
        "--no-replay",
        action="store_true",
        help="skip the closed-loop replay in the simulator (faster)",
    )


def run(args: argparse.Namespace) -> int:
    """Analyze, print the plain-language summary, write JSON and plots."""
    from tqdm import tqdm

    from quadgs.analyzer.core import analyze

    bar = tqdm(total=1, desc="analyze", unit="step", disable=not sys.stderr.isatty(), leave=False)

    def progress(stage: str, done: int, total: int) -> None:
        bar.total = total
        bar.set_description(stage)
        bar.n = done
        bar.refresh()

    try:
        result = analyze(
            args.recording,
            report_dir=args.report,
            progress=progress,
            closed_loop=not args.no_replay,
            reference=args.reference,
        )
    finally:
        bar.close()
    if args.json:
        result.write_json(args.json)
    print(result.summary())
    return 0
