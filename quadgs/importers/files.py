"""Opening a log file whatever its compression: the plain bytes, or a plain path to seek in.

The readers of every format use these; :mod:`quadgs.importers.detect` chooses the reader.
"""

from __future__ import annotations

import contextlib
import gzip
import os
import shutil
import tempfile
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

from quadgs.importers.errors import LogImportError

GZIP_MAGIC = b"\x1f\x8b"

#: ``progress(done, total)`` in bytes or messages, for a progress bar.
Progress = Callable[[int, int], None]


def is_gzip(path: str | os.PathLike) -> bool:
    """Whether the file starts with gzip's magic bytes."""
    with open(path, "rb") as handle:
        return handle.read(2) == GZIP_MAGIC


@contextlib.contextmanager
def open_binary(path: str | os.PathLike) -> Iterator[BinaryIO]:
    """The file's bytes, decompressed on the fly when it is gzip."""
    if is_gzip(path):
        with gzip.open(path, "rb") as handle:
            yield handle  # type: ignore[misc]
    else:
        with open(path, "rb") as handle:
            yield handle


@contextlib.contextmanager
def seekable_path(path: str | os.PathLike) -> Iterator[str]:
    """A plain file path for readers that seek or map the file: the file itself, or for a
    gzip file a temporary copy decompressed in chunks (never held in memory)."""
    if not is_gzip(path):
        yield str(path)
        return
    with tempfile.TemporaryDirectory(prefix="quadgs-import-") as tmp:
        plain = Path(tmp) / Path(path).name.removesuffix(".gz")
        try:
            with gzip.open(path, "rb") as src, open(plain, "wb") as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
        except (EOFError, OSError, zlib.error) as exc:
            raise LogImportError(f"{path}: the gzip stream is damaged or cut ({exc})") from None
        yield str(plain)
