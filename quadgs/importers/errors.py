"""Errors of the log importers."""

from quadgs.errors import QuadgsError


class LogImportError(QuadgsError, ValueError):
    """A log that cannot be imported; the message names the file and what is wrong."""
