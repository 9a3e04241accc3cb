"""Command scripts for the batch simulator (CLI.md's ``CMDS.csv``).

A script is a CSV file with the header ``t,var,value`` and one uplink packet per row:
``t`` in seconds **since power-on** of the vehicle (the firmware boots first: about 0.5 s for
``v2``, about 65 s for ``thesis``; a packet sent during the boot waits in the receive buffer
like on the real board), ``var`` and ``value`` the VAR and VALUE bytes of PROTOCOL.md
(0..254). ``var`` may also be a name of :class:`protocol.uplink.Var` (``ROLL``,
``height``...). Rows need not be sorted; packets with equal times keep their file order.
Blank lines and lines starting with ``#`` are ignored.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadgs.errors import QuadgsError
from quadgs.protocol.uplink import MAX_VALUE, START_BYTE, Var, encode

HEADER = ("t", "var", "value")


class CommandError(QuadgsError, ValueError):
    """A command script that cannot be read; the message names the file and the line."""


@dataclass(frozen=True)
class Command:
    """One uplink packet at a time since power-on.

    Attributes
    ----------
    t_s : float
        Time since power-on [s], >= 0.
    var : int
        VAR byte, 0..254.
    value : int
        VALUE byte, 0..254.
    """

    t_s: float
    var: int
    value: int

    def to_bytes(self) -> bytes:
        """The packet's three bytes."""
        return encode(self.var, self.value)


def _byte(text: str, what: str, where: str, names: bool) -> int:
    text = text.strip()
    if names and text.upper() in Var.__members__:
        return int(Var[text.upper()])
    try:
        number = float(text)
    except ValueError:
        hint = f" or one of {', '.join(Var.__members__)}" if names else ""
        raise CommandError(f"{where}: {what} {text!r} is not a number{hint}") from None
    if not number.is_integer() or not 0 <= number <= MAX_VALUE:
        raise CommandError(f"{where}: {what} {text!r} must be a whole number in 0..{MAX_VALUE}")
    return int(number)


def read_commands(path: str | os.PathLike[str]) -> tuple[Command, ...]:
    """Read a command script.

    Parameters
    ----------
    path : str or path
        The CSV file.

    Returns
    -------
    tuple of Command
        Sorted by time (stable).

    Raises
    ------
    CommandError
        For a missing header, a wrong number of cells, a time that is not a finite number
        >= 0, or a VAR or VALUE outside 0..254; the message names the file and line.
    FileNotFoundError
        If the file does not exist.
    """
    name = str(path)
    with Path(path).open(newline="", encoding="utf-8-sig") as f:
        rows = list(enumerate(csv.reader(f), start=1))
    content = [(n, row) for n, row in rows if row and not row[0].lstrip().startswith("#")]
    content = [(n, row) for n, row in content if any(cell.strip() for cell in row)]
    if not content:
        raise CommandError(f"{name}: empty; expected a header t,var,value")
    line, header = content[0]
    if tuple(cell.strip().lower() for cell in header) != HEADER:
        got = ",".join(header)
        raise CommandError(f"{name}:{line}: expected the header t,var,value, got {got}")
    commands = []
    for line, row in content[1:]:
        where = f"{name}:{line}"
        if len(row) != 3:
            raise CommandError(f"{where}: expected 3 cells (t,var,value), got {len(row)}")
        try:
            t_s = float(row[0])
        except ValueError:
            raise CommandError(f"{where}: time {row[0].strip()!r} is not a number") from None
        if not math.isfinite(t_s) or t_s < 0:
            raise CommandError(f"{where}: time {row[0].strip()!r} must be >= 0 s")
        var = _byte(row[1], "var", where, names=True)
        value = _byte(row[2], "value", where, names=False)
        commands.append(Command(t_s, var, value))
    return tuple(sorted(commands, key=lambda c: c.t_s))


def write_commands(path: str | os.PathLike[str], commands: Iterable[Command]) -> None:
    """Write a command script that :func:`read_commands` reads back unchanged."""
    with Path(path).open("w", newline="", encoding="utf-8") as f:
        f.write(",".join(HEADER) + "\n")
        for c in commands:
            f.write(f"{c.t_s!r},{c.var},{c.value}\n")


CommandsLike = str | os.PathLike[str] | Sequence[Command] | Sequence[tuple[float, int, int]]


def as_commands(commands: CommandsLike) -> tuple[Command, ...]:
    """Commands from a script path, :class:`Command` objects or ``(t_s, var, value)`` tuples."""
    if isinstance(commands, str | os.PathLike):
        return read_commands(commands)
    out = []
    for k, c in enumerate(commands):
        if not isinstance(c, Command):
            try:
                t_s, var, value = c
            except (TypeError, ValueError):
                raise CommandError(f"command {k}: expected (t_s, var, value), got {c!r}") from None
            c = Command(float(t_s), int(var), int(value))
        if not math.isfinite(c.t_s) or c.t_s < 0:
            raise CommandError(f"command {k}: time {c.t_s!r} must be >= 0 s")
        for what, byte in (("var", c.var), ("value", c.value)):
            if not 0 <= byte <= MAX_VALUE:
                raise CommandError(f"command {k}: {what} {byte} must be in 0..{MAX_VALUE}")
        out.append(c)
    return tuple(sorted(out, key=lambda c: c.t_s))


def uplink_stream(commands: Sequence[Command]) -> tuple[np.ndarray, np.ndarray]:
    """The commands as one byte stream with the arrival time of each packet.

    Returns
    -------
    data : numpy.ndarray
        ``uint8[3 n]``, the packets back to back.
    t_s : numpy.ndarray
        ``float64[n]``, packet ``k`` occupies ``data[3k:3k+3]``.
    """
    packets = np.empty((len(commands), 3), dtype=np.uint8)
    packets[:, 0] = START_BYTE
    packets[:, 1] = [c.var for c in commands]
    packets[:, 2] = [c.value for c in commands]
    return packets.reshape(-1), np.array([c.t_s for c in commands], dtype=float)
