"""The recording analyzer: what physics a recording shows that the nominal model lacks.

``analyze(path)`` returns an :class:`AnalysisResult` (``verdict``, ``findings``,
``to_json()``, ``summary()``); ``quadgs analyze`` is its command line (:mod:`analyzer.cli`).
"""

from analyzer.core import AnalysisResult, Finding, analyze
from analyzer.errors import AnalysisError

__all__ = ["AnalysisError", "AnalysisResult", "Finding", "analyze"]
