"""``quadgs import LOG [--out TABLE.csv]``: a log of another flight stack as a flight table.

Without ``--out`` it prints what the log has (channels, rates, sources), what it lacks and
the warnings (docs/flight-table.md).
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The importer's flags."""
    parser.add_argument(
        "log",
        help="PX4 ULog, ArduPilot DataFlash (.bin, text .log), MAVLink telemetry (.tlog) "
        "or a bracket-prefixed table log; plain or gzip",
    )
    parser.add_argument("--out", metavar="TABLE.csv", help="write the flight table as CSV here")


def run(args: argparse.Namespace) -> int:
    """Import, describe, and write the CSV."""
    from tqdm import tqdm

    from quadgs.importers.detect import import_log
    from quadgs.importers.export import write_table_csv

    bar = tqdm(desc="import", unit="line", disable=not sys.stderr.isatty(), leave=False)

    def progress(done: int, total: int) -> None:
        if total:
            bar.total = total
        bar.n = done
        bar.refresh()

    try:
        table = import_log(args.log, progress)
    finally:
        bar.close()
    print(table.describe())
    if args.out:
        rows = write_table_csv(table, args.out)
        print(f"wrote {rows} rows to {args.out}")
    return 0
