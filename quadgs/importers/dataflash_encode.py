"""Write DataFlash binary logs: the encoder beside the binary reader.

For round-trip tests of :mod:`quadgs.importers.dataflash_bin` and for writing simulated
flights as logs another tool (MAVExplorer, the ArduPilot log viewers) opens. Pure: encodes
to bytes, the caller writes them.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

HEAD = b"\xa3\x95"
FMT_TYPE = 0x80
#: struct code and multiplier of each format character (the value logged is value / mult).
FORMATS: dict[str, tuple[str, float | None]] = {
    "b": ("b", None),
    "B": ("B", None),
    "h": ("h", None),
    "H": ("H", None),
    "i": ("i", None),
    "I": ("I", None),
    "f": ("f", None),
    "d": ("d", None),
    "n": ("4s", None),
    "N": ("16s", None),
    "Z": ("64s", None),
    "c": ("h", 0.01),
    "C": ("H", 0.01),
    "e": ("i", 0.01),
    "E": ("I", 0.01),
    "L": ("i", 1e-7),
    "M": ("B", None),
    "q": ("q", None),
    "Q": ("Q", None),
}


@dataclass(frozen=True)
class MessageFormat:
    """One message type.

    Attributes
    ----------
    type_id : int
        The type byte (0..255, 128 is FMT itself).
    name : str
        Up to four characters.
    formats : str
        One format character per column.
    columns : tuple of str
        Field names.
    """

    type_id: int
    name: str
    formats: str
    columns: tuple[str, ...]

    @property
    def struct(self) -> struct.Struct:
        """The body's layout."""
        return struct.Struct("<" + "".join(FORMATS[c][0] for c in self.formats))

    @property
    def length(self) -> int:
        """Message length [bytes] with its 3-byte header."""
        return 3 + self.struct.size


def encode_fmt(fmt: MessageFormat, length: int | None = None) -> bytes:
    """The FMT message defining ``fmt`` (``length`` overrides the true one, for tests)."""
    body = struct.pack(
        "<BB4s16s64s",
        fmt.type_id,
        fmt.length if length is None else length,
        fmt.name.encode(),
        fmt.formats.encode(),
        ",".join(fmt.columns).encode(),
    )
    return HEAD + bytes([FMT_TYPE]) + body


def encode_message(fmt: MessageFormat, values: Sequence[object]) -> bytes:
    """One message of type ``fmt`` with ``values`` in physical units (scaled here)."""
    if len(values) != len(fmt.formats):
        raise ValueError(f"{fmt.name}: {len(values)} values for {len(fmt.formats)} fields")
    packed = []
    for code, value in zip(fmt.formats, values, strict=True):
        mult = FORMATS[code][1]
        if isinstance(value, str):
            packed.append(value.encode())
        elif mult is not None:
            packed.append(round(float(value) / mult))  # type: ignore[arg-type]
        elif FORMATS[code][0] in "fd":
            packed.append(float(value))  # type: ignore[arg-type]
        else:
            packed.append(int(value))  # type: ignore[call-overload]
    return HEAD + bytes([fmt.type_id]) + fmt.struct.pack(*packed)
