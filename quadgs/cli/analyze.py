"""``quadgs analyze REC.csv --json OUT.json [--report DIR]`` (RECORDING.md).

``REC.csv`` may also be a hardware log of another flight stack (PX4 ULog, ArduPilot
DataFlash binary or text, a MAVLink telemetry log, bracket-prefixed tables; plain or gzip),
chosen by its content: docs/flight-table.md.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from quadgs.errors import QuadgsError


class OutputPathError(QuadgsError, ValueError):
    """An output path that cannot be written: said before any work is done."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The analyzer's flags."""
    parser.add_argument(
        "recording",
        help="the recording (quadrec/1 CSV or .csv.gz, full profile) or a PX4, ArduPilot or "
        "research-stack log (docs/flight-table.md)",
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
        "--set-down-heading",
        metavar="DEG",
        type=_heading_deg,
        help="the heading the vehicle was set down at before power-on [deg from north, "
        "clockwise]; the compass at rest is read against it (default: north)",
    )
    parser.add_argument(
        "--no-replay",
        action="store_true",
        help="skip the closed-loop replay in the simulator (faster)",
    )
    parser.add_argument(
        "--trace",
        metavar="FILE",
        nargs="?",
        const="-",
        help="write the model search's trace (one line per round: each tested candidate's "
        "gain, robust Wald, held-out gain and verdict; what entered, left or was swapped and "
        "why) to FILE, or to stderr without one (docs/analyzer.md)",
    )


def _heading_deg(text: str) -> float:
    """A heading [deg]: any finite number (argparse turns the error into one line, exit 2)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"a heading in degrees from north, got {text!r}")
    return value


def _writable_parent(flag: str, path: Path) -> None:
    parent = path.parent
    if not parent.exists():
        raise OutputPathError(f"{flag} {path}: the directory {parent} does not exist")
    if not parent.is_dir():
        raise OutputPathError(f"{flag} {path}: {parent} is a file, not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"{flag} {path}: no permission to write in {parent}")


def _writable_file(flag: str, path: Path, example: str = "") -> None:
    if path.is_dir():
        raise OutputPathError(f"{flag} {path}: is a directory; give a file name{example}")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputPathError(f"{flag} {path}: the file exists and cannot be written")
    _writable_parent(flag, path)


def check_outputs(
    json_path: str | None, report_dir: str | None, trace_path: str | None = None
) -> None:
    """Refuse output paths that cannot be written, before the analysis runs.

    Raises
    ------
    OutputPathError
        One line naming the flag and the path: ``--json`` naming a directory or a file that
        cannot be replaced, in a missing directory; ``--report`` naming a file, or a new
        directory whose parent is missing or not writable.
    """
    if json_path is not None:
        _writable_file("--json", Path(json_path), " (OUT.json)")
    if report_dir is not None:
        path = Path(report_dir)
        if path.exists() and not path.is_dir():
            raise OutputPathError(f"--report {path}: is a file; --report names a directory")
        if path.is_dir():
            if not os.access(path, os.W_OK | os.X_OK):
                raise OutputPathError(f"--report {path}: no permission to write in it")
        else:
            _writable_parent("--report", path)
    if trace_path is not None and trace_path != "-":
        _writable_file("--trace", Path(trace_path))
    same = json_path is not None and report_dir is not None
    if same and Path(json_path).resolve() == Path(report_dir).resolve():
        raise OutputPathError(f"--json and --report both name {json_path}")


def run(args: argparse.Namespace) -> int:
    """Analyze, print the plain-language summary, write JSON and plots."""
    check_outputs(args.json, args.report, args.trace)
    from tqdm import tqdm

    from quadgs.analyzer.limits import RowChecks
    from quadgs.importers.detect import foreign_kind
    from quadgs.protocol.recording import read_recording

    # A log of another flight stack is told by its content and imported by the analysis; a
    # recording of ours is read and checked before the analysis is even imported (seconds of
    # scipy and numba), so a bad file is answered at once. A pipe is read once, as ours.
    if Path(args.recording).is_file() and foreign_kind(args.recording) is not None:
        recording: object = args.recording
    else:
        recording = read_recording(args.recording, strict=False, check=RowChecks(args.recording))

    from quadgs.analyzer.core import analyze
    from quadgs.simulator.calibration import provenance

    bar = tqdm(total=1, desc="analyze", unit="step", disable=not sys.stderr.isatty(), leave=False)

    def progress(stage: str, done: int, total: int) -> None:
        bar.total = total
        bar.set_description(stage)
        bar.n = done
        bar.refresh()

    trace_file = None
    if args.trace == "-":

        def trace(line: str) -> None:
            bar.write(line, file=sys.stderr)
    elif args.trace is not None:
        try:
            trace_file = open(args.trace, "w", encoding="utf-8")  # noqa: SIM115 (closed below)
        except OSError as error:
            raise OutputPathError(
                f"--trace {args.trace}: cannot write ({error.strerror})"
            ) from None

        def trace(line: str) -> None:
            trace_file.write(line + "\n")
            trace_file.flush()
    else:
        trace = None
    try:
        result = analyze(
            recording,
            report_dir=args.report,
            progress=progress,
            closed_loop=not args.no_replay,
            reference=args.reference,
            set_down_heading_deg=args.set_down_heading,
            trace=trace,
        )
    finally:
        bar.close()
        if trace_file is not None:
            trace_file.close()
    if args.json:
        # What a recording of ours was made against, for --calibration (simulator.calibration);
        # an imported log's analysis says its own vehicle.
        extra = provenance(recording.meta) if hasattr(recording, "meta") else None
        try:
            result.write_json(args.json, extra=extra)
        except OSError as error:  # changed since the check (removed, filled up)
            raise OutputPathError(f"--json {args.json}: cannot write ({error.strerror})") from None
    print(result.summary())
    return 0
