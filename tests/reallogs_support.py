"""Where the shared hardware logs are (``../shared/reallogs`` beside the repository, or
``$QUADGS_SHARED/reallogs``), and a skip marker for when they are absent. The logs are read
in place, never copied into the project."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def reallogs_dir() -> Path | None:
    """The folder of shared hardware logs, or None when it is not there."""
    candidates = []
    if os.environ.get("QUADGS_SHARED"):
        candidates.append(Path(os.environ["QUADGS_SHARED"]) / "reallogs")
    candidates.append(Path(__file__).resolve().parents[1].parent / "shared" / "reallogs")
    return next((c for c in candidates if (c / "README.md").is_file()), None)


REALLOGS = reallogs_dir()

needs_reallogs = pytest.mark.skipif(
    REALLOGS is None,
    reason="the shared hardware logs (../shared/reallogs or $QUADGS_SHARED/reallogs) are absent",
)


def reallog(relative: str) -> Path:
    """A shared log by its path inside reallogs/ (skips the test if the file is missing)."""
    assert REALLOGS is not None
    path = REALLOGS / relative
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    return path
