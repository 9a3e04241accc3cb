"""Bracket-prefixed comma tables: ``[wallclock] [thread] [Tag] [id] [seq] v1, v2, ...``.

Research flight stacks built on Boost.Log write lines like this; each tag is one table whose
first line is a header row of ``Name [unit]`` cells. This reader is generic: it knows nothing
of any stack's column names (the mapping into the flight table is
:mod:`quadgs.importers.research`). It streams the file line by line and keeps only numbers.
"""

from __future__ import annotations

import io
import os
import re
from dataclasses import dataclass, field

import numpy as np

from quadgs.importers.detect import Progress, open_binary
from quadgs.importers.errors import LogImportError

_PREFIX = re.compile(r"^\[([^\]]*)\] \[([^\]]*)\] \[([^\]]*)\] \[([^\]]*)\] \[([^\]]*)\] ?")
_UNIT = re.compile(r"^(.*?)\s*\[([^\]]*)\]$")
#: Rows gathered before they are packed into one array block.
_BLOCK_ROWS = 4096


@dataclass(frozen=True)
class BracketTable:
    """One tag's table.

    Attributes
    ----------
    tag : str
        The tag (third bracket), e.g. ``"LogDataTag"``.
    names : tuple of str
        Column names without their units, in order.
    units : tuple of str
        Each column's unit as the header wrote it (``""`` where it gave none).
    values : numpy.ndarray
        ``(rows, columns)`` float64 (NaN for a cell that is not a number).
    header_line : int
        The header's line number (1-based).
    skipped : int
        Data rows left out because their cell count did not match the header.
    first_skipped_line : int
        The first of those (0 for none).
    """

    tag: str
    names: tuple[str, ...]
    units: tuple[str, ...]
    values: np.ndarray
    header_line: int
    skipped: int = 0
    first_skipped_line: int = 0
    _index: dict[str, int] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._index.update({n: i for i, n in enumerate(self.names)})

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def column(self, name: str) -> np.ndarray:
        """The column named ``name`` (without its unit)."""
        return self.values[:, self._index[name]]

    def unit(self, name: str) -> str:
        """The unit the header gave ``name``."""
        return self.units[self._index[name]]


class _Builder:
    """Rows of one tag while the file is read."""

    def __init__(self, tag: str, cells: list[str], line: int) -> None:
        self.tag = tag
        self.header_line = line
        names, units = [], []
        for cell in cells:
            match = _UNIT.match(cell)
            names.append(match.group(1) if match else cell)
            units.append(match.group(2) if match else "")
        self.names = tuple(names)
        self.units = tuple(units)
        self.rows: list[list[str]] = []
        self.blocks: list[np.ndarray] = []
        self.skipped = 0
        self.first_skipped = 0

    def add(self, cells: list[str], line: int) -> None:
        if len(cells) != len(self.names):
            self.skipped += 1
            self.first_skipped = self.first_skipped or line
            return
        self.rows.append(cells)
        if len(self.rows) >= _BLOCK_ROWS:
            self._pack()

    def _pack(self) -> None:
        if not self.rows:
            return
        try:
            block = np.array(self.rows, dtype=np.float64)
        except ValueError:
            block = np.array([[_number(c) for c in row] for row in self.rows], dtype=np.float64)
        self.blocks.append(block)
        self.rows = []

    def table(self) -> BracketTable:
        self._pack()
        values = np.concatenate(self.blocks) if self.blocks else np.zeros((0, len(self.names)))
        return BracketTable(
            tag=self.tag,
            names=self.names,
            units=self.units,
            values=values,
            header_line=self.header_line,
            skipped=self.skipped,
            first_skipped_line=self.first_skipped,
        )


def _number(cell: str) -> float:
    try:
        return float(cell)
    except ValueError:
        return float("nan")


def _cells(rest: str) -> list[str]:
    cells = [c.strip() for c in rest.rstrip("\r\n").split(",")]
    while cells and cells[-1] == "":
        cells.pop()
    return cells


def _is_header(cells: list[str]) -> bool:
    return bool(cells) and any(not _looks_numeric(c) for c in cells)


def _looks_numeric(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def read_bracket_tables(
    path: str | os.PathLike, progress: Progress | None = None
) -> dict[str, BracketTable]:
    """Read every tag's table of a bracket-prefixed log (plain or gzip).

    Parameters
    ----------
    path : str or path
        The log.
    progress : callable, optional
        ``progress(lines_done, 0)`` every 10 000 lines (the total is not known ahead).

    Returns
    -------
    dict of str to BracketTable
        By tag, in the order the tags first appear.

    Raises
    ------
    LogImportError
        Naming the file and line: a line without the bracket prefix, a tag whose first row is
        not a header, or no data at all.
    """
    builders: dict[str, _Builder] = {}
    number = 0
    with open_binary(path) as raw:
        text = io.TextIOWrapper(raw, encoding="utf-8", errors="replace", newline="")
        try:
            for number, line in enumerate(text, start=1):
                if not line.strip():
                    continue
                match = _PREFIX.match(line)
                if match is None:
                    raise LogImportError(
                        f"{path} line {number}: not a '[time] [thread] [tag] [id] [seq] "
                        f"values' line ({line[:40].strip()!r})"
                    )
                tag = match.group(3)
                cells = _cells(line[match.end() :])
                builder = builders.get(tag)
                if builder is None:
                    if not _is_header(cells):
                        raise LogImportError(
                            f"{path} line {number}: the first {tag} row is numbers; the header "
                            "row of column names is missing"
                        )
                    builders[tag] = _Builder(tag, cells, number)
                else:
                    builder.add(cells, number)
                if progress is not None and number % 10000 == 0:
                    progress(number, 0)
        except (EOFError, OSError) as exc:
            raise LogImportError(
                f"{path} line {number}: the file is cut or damaged ({exc})"
            ) from None
    if not builders:
        raise LogImportError(f"{path}: no table rows")
    return {tag: b.table() for tag, b in builders.items()}
