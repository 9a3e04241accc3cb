"""Task functions for the executor tests: workers import them by this module's name."""

from pathlib import Path


def square(x: int) -> int:
    return x * x


def fail_once(marker: str) -> str:
    """Fails the first time it sees ``marker`` missing (and creates it), then succeeds."""
    path = Path(marker)
    if not path.exists():
        path.write_text("tried")
        raise RuntimeError("the first attempt fails on purpose")
    return "second time lucky"


def always_fail(x: int) -> int:
    raise ValueError(f"task {x} always fails")
