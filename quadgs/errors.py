"""The root of the project's exception tree.

Every error the project raises on purpose, for a person to read, derives from
:class:`QuadgsError` and from the builtin it refines (``ValueError`` for bad input,
``OSError`` for a device or a port), so callers may catch either. The command line prints
its message on one line and exits 2; anything else is an internal error.
"""


class QuadgsError(Exception):
    """An error whose message says what went wrong and where, for the user."""
