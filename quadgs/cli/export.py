"""``quadgs export REC.csv --mcap OUT.mcap [--analysis OUT.json]``: a recording as MCAP.

The recording's rows become MCAP channels (docs/mcap.md) that Foxglove and PlotJuggler open.
With ``--analysis`` the nominal model and the fitted model (the analysis's findings) fly the
recording's setpoints in the simulator, and their height and mean PWM are written beside the
recorded ones (``/model/nominal``, ``/model/fitted``), so the mismatch is seen in one plot.
``OUT.json`` is an analysis of this recording by ``quadgs analyze --json``; when the file does
not exist the analysis is run and written there first.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from quadgs.errors import QuadgsError


class ExportError(QuadgsError, ValueError):
    """An export that cannot be done as asked."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``quadgs export``."""
    parser.add_argument("recording", metavar="REC.csv", help="a quadrec/1 recording")
    parser.add_argument("--mcap", required=True, metavar="OUT.mcap", help="the MCAP file to write")
    parser.add_argument(
        "--analysis",
        metavar="OUT.json",
        help="add the nominal and fitted models' simulations from this analysis of REC "
        "(run and written here when the file does not exist)",
    )


def _bar(desc: str, total: int):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="row", disable=not sys.stderr.isatty(), leave=False)


def _effect_specs(recording, path: Path) -> list[str]:
    """The fitted effects' simulator specs, from ``path`` or from a new analysis written there."""
    if not path.exists():
        from quadgs.analyzer.core import analyze

        bar = _bar("analyze", 1)

        def progress(stage: str, done: int, total: int) -> None:
            bar.total, bar.n = total, done
            bar.set_description(stage)
            bar.refresh()

        try:
            result = analyze(recording, progress=progress, closed_loop=False)
        finally:
            bar.close()
        result.write_json(path)
        return [spec for finding in result.findings for spec in finding.sim_effects]
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise ExportError(f"--analysis {path}: not a readable analysis ({error})") from None
    if not isinstance(data, dict) or data.get("format") != "quadrec-analysis/1":
        raise ExportError(f"--analysis {path}: not a quadrec-analysis/1 file")
    if data.get("recording") != Path(recording.path).name:
        raise ExportError(
            f"--analysis {path} is the analysis of {data.get('recording')!r}, "
            f"not of {Path(recording.path).name!r}"
        )
    specs = []
    for finding in data.get("findings", []):
        if "sim_effects" not in finding:
            raise ExportError(
                f"--analysis {path}: finding {finding.get('effect')!r} has no simulator specs "
                "(written by an older quadgs): delete the file and export again to re-run it"
            )
        specs += finding["sim_effects"]
    return specs


def run(args: argparse.Namespace) -> int:
    """Write the MCAP file; print what it holds."""
    from quadgs.groundstation.mcap_writer import McapRecordingWriter
    from quadgs.protocol.recording import read_recording

    recording = read_recording(args.recording)
    out = Path(args.mcap)
    if out.resolve() == Path(args.recording).resolve():
        raise ExportError("--mcap would overwrite the recording itself")
    models = None
    if args.analysis is not None:
        from quadgs.analyzer.flight import load_flight
        from quadgs.analyzer.replay import closed_loop_replay

        specs = _effect_specs(recording, Path(args.analysis))
        loop = closed_loop_replay(load_flight(recording), specs)
        if loop is None:
            raise ExportError(f"the simulator cannot fly the setpoints of {args.recording}")
        models = (loop, specs)
    columns = list(recording.columns)
    n = len(recording.data[columns[0]]) if columns else 0
    try:
        writer = McapRecordingWriter(out, recording.meta, columns)
    except OSError as error:
        raise ExportError(f"cannot write {out}: {error.strerror}") from None
    bar = _bar("export", n)
    try:
        data = recording.data
        for i in range(n):
            writer.write_row({c: float(data[c][i]) for c in columns})
            if i % 500 == 0:
                bar.update(min(500, n - i))
        if models is not None:
            loop, specs = models
            t_s = loop.t_s
            writer.write_model(
                "nominal", t_s, {"z": loop.nominal["z"], "pwm_mean": loop.nominal["pwm"]}
            )
            if loop.corrected is not None:
                writer.write_model(
                    "fitted", t_s, {"z": loop.corrected["z"], "pwm_mean": loop.corrected["pwm"]}
                )
    finally:
        bar.close()
        writer.close()
    what = f"{n} rows"
    if models is not None:
        loop, specs = models
        what += ", the nominal model" + (
            f" and the fitted one ({', '.join(specs)})"
            if loop.corrected is not None
            else " (the analysis found nothing to fit)"
        )
    print(f"quadgs export: {out}: {what}")
    return 0
