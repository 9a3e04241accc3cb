"""The recording analyzer: what physics a recording shows that the nominal model lacks.

``analyze(path)`` returns an :class:`AnalysisResult` (``verdict``, ``findings``,
``to_json()``, ``summary()``); ``quadgs analyze`` is its command line (:mod:`quadgs.cli.analyze`).
"""

from quadgs.analyzer.core import AnalysisResult, Finding, analyze
from quadgs.analyzer.errors import AnalysisError

__all__ = ["AnalysisError", "AnalysisResult", "Finding", "analyze"]
