"""The recording analyzer: what physics a recording shows that the nominal model lacks.

``analyze(path)`` returns an :class:`AnalysisResult` (``verdict``, ``findings``,
``to_json()``, ``summary()``); ``quadgs analyze`` is its command line (:mod:`quadgs.cli.analyze`).

The analysis (scipy, the simulator) is imported on first use, so that reading and checking
a recording (:mod:`analyzer.limits`, :mod:`analyzer.flight`) answers at once.
"""

from quadgs.analyzer.errors import AnalysisError

__all__ = ["AnalysisError", "AnalysisResult", "Finding", "analyze"]


def __getattr__(name: str) -> object:
    if name in ("AnalysisResult", "Finding", "analyze"):
        from quadgs.analyzer import core

        return getattr(core, name)
    raise AttributeError(f"module 'quadgs.analyzer' has no attribute {name!r}")
