"""Errors of the recording analyzer."""

from quadgs.errors import QuadgsError


class AnalysisError(QuadgsError, ValueError):
    """A recording the analyzer cannot use; the message names the file and, where it can, the
    line."""
