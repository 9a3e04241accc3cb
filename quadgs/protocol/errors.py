"""The protocol package's errors.

Each refines :class:`quadgs.errors.QuadgsError` and the builtin a caller would catch anyway:
bad bytes or bad values are a ``ValueError``, a device or a port that fails is an ``OSError``.
"""

from quadgs.errors import QuadgsError


class ProtocolError(QuadgsError, ValueError):
    """A value that cannot be put on the wire (out of range, wrong count, unknown name)."""


class LinkError(QuadgsError, OSError):
    """A link that cannot be opened: no such device, a port already in use, a bad URL."""


class RecordingError(QuadgsError, ValueError):
    """A recording that cannot be read or written; the message names the file and the line."""
