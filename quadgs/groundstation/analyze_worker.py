"""The analyzer in a child process for the dashboard's Analyze panel.

``python -m quadgs.groundstation.analyze_worker REC.csv OUT.json REPORT_DIR`` runs
:func:`analyzer.core.analyze` and speaks one JSON object per line on stdout:
``{"progress": [stage, done, total]}`` while it works, then ``{"done": OUT.json}`` or
``{"error": message}`` (a recording it cannot analyse; exit status 2). ``OUT.json`` holds
RECORDING.md's ``quadrec-analysis/1`` object plus ``summary``, the plain-language text.

A child process keeps the analysis off the dashboard's interpreter: the analyzer's numpy and
matplotlib work holds the GIL for long stretches that would stall the 25 Hz plot pusher, and a
crash in compiled code ends only the child.
"""

from __future__ import annotations

import json
import sys

from quadgs.errors import QuadgsError


def _say(message: dict[str, object]) -> None:
    sys.stdout.write(json.dumps(message) + "\n")
    sys.stdout.flush()


def main(argv: list[str]) -> int:
    """Analyze ``argv[0]``, write ``argv[1]`` and the plots into ``argv[2]``.

    Parameters
    ----------
    argv : list of str
        Recording path, output JSON path, report directory.

    Returns
    -------
    int
        0 when the analysis was written, 2 for a recording it cannot analyse.
    """
    if len(argv) != 3:
        _say({"error": "usage: python -m quadgs.groundstation.analyze_worker REC.csv OUT.json DIR"})
        return 2
    recording, out_json, report_dir = argv
    from quadgs.analyzer.core import analyze
    from quadgs.importers.detect import foreign_kind
    from quadgs.protocol.recording import read_recording
    from quadgs.simulator.calibration import provenance

    def progress(stage: str, done: int, total: int) -> None:
        _say({"progress": [stage, done, total]})

    try:
        # A log of another flight stack is imported by the analysis itself (told by content).
        rec = None if foreign_kind(recording) else read_recording(recording, strict=False)
        result = analyze(
            recording if rec is None else rec, report_dir=report_dir, progress=progress
        )
    except QuadgsError as error:
        _say({"error": " ".join(str(error).split())})
        return 2
    except OSError as error:
        _say({"error": f"{recording}: {error.strerror or error}"})
        return 2
    made_against = {} if rec is None else provenance(rec.meta)
    result.write_json(out_json, extra={"summary": result.summary(), **made_against})
    _say({"done": out_json})
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
