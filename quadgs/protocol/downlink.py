r"""The downlink: ASCII telemetry lines from the vehicle (PROTOCOL.md).

Lines end in ``\r\n`` (``Serial.println``); the splitter also accepts a bare ``\n``.

Basic profile (thesis firmware, v2 by default): ``height,W``, each printed the way the
Arduino core's ``Print::printFloat(x, 2)`` prints a ``double`` on the AVR, where a double is
an IEEE single: ``nan``/``inf``/``ovf`` for the odd cases; ``-`` and the magnitude if
``x < 0``; ``x += 0.005`` (0.5 divided by 10 twice, in single precision); the integer part;
``.``; then twice: ``x = 10 * fraction``, print its integer part, keep its fraction. So
``-0.001`` prints ``-0.00``. :func:`format_basic` does this operation for operation in
``float32``.

Full profile (v2): ``#fields,<name>,...`` names the fields; data lines carry the values in
that order, then ``*HH``: the XOR of every byte before the ``*``, as two upper-case hex
digits. Each field is printed with the fixed number of decimals of :data:`FIELD_DECIMALS`:

- decimals ``d > 0``: ``p = (float)x * (float)10^d`` in single precision, ``n = lroundf(p)``
  (round half away from zero), then ``-`` if ``n < 0``, ``|n| / 10^d``, ``.``, and
  ``|n| % 10^d`` with ``d`` digits, zero padded. No exponent, never ``-0.000``.
- ``d == 0``: the field is an integer in the firmware (millis, StopEngine, heading,
  servo widths), printed as a ``long``; a float given here is rounded half away from zero.
- a value that is NaN or infinite, or whose ``|x * 10^d|`` reaches 2^31 (where ``lroundf``
  stops being defined on the AVR's 32-bit long), prints ``nan`` (the parser rejects that
  line); the firmware checks the same before calling ``lroundf``.

The C firmware prints the same bytes with integer arithmetic on ``n``.

Parsing (:class:`TelemetryParser`), one line at a time:

1. a byte outside printable ASCII (0x20..0x7E, tab) -> rejected ``non_ascii``;
   longer than ``max_line`` bytes -> ``too_long``;
2. ``#fields,...`` -> :class:`FieldsHeader`, which sets the field list; names must be
   identifiers, unique (``bad_header`` otherwise). :func:`format_fields_header` ends the line
   with ``*HH`` like a data line, and then any names go. A header without ``*HH`` is taken
   only if every name is one of :data:`FIELD_DECIMALS`: a header cut short (``...,z_``) or
   with a flipped letter must not relabel the data lines that follow;
3. a line that starts with a digit, ``-`` or ``.`` is data: with a ``*`` it is a full line
   (``checksum``, then ``field_count``, then ``not_a_number``); without, a basic line: two
   fields (``field_count``), each ``-?digits.dd`` (``not_a_number``). A two-field line with
   the Arduino's ``nan``, ``inf`` or ``ovf`` in it is a rejected basic line too;
4. anything else is a :class:`StatusLine` (firmwares start status text with a letter).

Before any ``#fields`` line has arrived, full lines are read with :data:`FULL_FIELDS`
(a station that starts mid-flight would otherwise wait up to 5 s for the next header).

What the checks guarantee: the checksum catches any single changed, inserted or deleted
byte (other than a NUL, rejected as non-ASCII anyway) and any odd number of flips of one bit
position; two lines merged (two ``*``) and the pieces of a split line (no ``*``, or too few
fields) fail on structure. Changes that cancel in the XOR (the same bit flipped in two bytes,
two equal bytes deleted) pass. Basic lines carry no check: a changed digit goes through;
a merged pair or a line cut inside its decimals fails the format.

Pure: no I/O, no threads.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from quadgs.protocol.errors import ProtocolError

FULL_FIELDS: tuple[str, ...] = (
    "t_ms",
    "armed",
    "phi",
    "theta",
    "psi",
    "z",
    "w",
    "p",
    "q",
    "r",
    "ax",
    "ay",
    "az",
    "heading",
    "pwm1",
    "pwm2",
    "pwm3",
    "pwm4",
    "phi_ref",
    "theta_ref",
    "z_ref",
)
"""The full profile's fields, in PROTOCOL.md's order."""

BASIC_FIELDS: tuple[str, ...] = ("z", "w")
"""What the two values of a basic line are, by full-profile name."""

FIELD_DECIMALS: Mapping[str, int] = MappingProxyType(
    {
        "t_ms": 0,
        "armed": 0,
        "phi": 4,
        "theta": 4,
        "psi": 4,
        "z": 3,
        "w": 3,
        "p": 3,
        "q": 3,
        "r": 3,
        "ax": 2,
        "ay": 2,
        "az": 2,
        "heading": 0,
        "pwm1": 0,
        "pwm2": 0,
        "pwm3": 0,
        "pwm4": 0,
        "phi_ref": 4,
        "theta_ref": 4,
        "z_ref": 3,
    }
)
"""Decimals printed per field: finer than each sensor's resolution (angles 1e-4 rad, 0.006
deg; heights 1 mm; one ADC step is 0.017 rad/s of gyro and 0.096 m/s^2 of accelerometer,
thesis A.4's scalings), so the print adds no error that matters, and a full line stays near
140 bytes."""

BASIC_DECIMALS = 2
LINE_END = b"\r\n"
FIELDS_PREFIX = "#fields"
DEFAULT_MAX_LINE = 256
"""Longest line accepted [bytes, without the line end]: a full line is about 140."""

REJECT_REASONS: tuple[str, ...] = (
    "checksum",
    "field_count",
    "not_a_number",
    "too_long",
    "non_ascii",
    "bad_header",
)

_F32 = np.float32
_LONG_LIMIT = 2.0**31  # lroundf returns a 32-bit long on the AVR
_ARDUINO_OVF = 4294967040.0
_BASIC_NUMBER = re.compile(r"-?[0-9]+\.[0-9]{2}")
# No leading zeros: Arduino's print never writes one, and a line that lost its first bytes
# to a split (the XOR checksum cannot see a lost "55", whose bytes cancel) starts with one.
_FULL_NUMBER = re.compile(r"-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_HEX2 = re.compile(r"[0-9A-Fa-f]{2}")
_PRINTABLE = frozenset(range(0x20, 0x7F)) | {0x09}
_ARDUINO_WORDS = frozenset(("nan", "inf", "ovf"))


def checksum(body: bytes) -> int:
    """XOR of every byte of ``body`` (the part of a line before ``*``), 0..255."""
    x = 0
    for b in body:
        x ^= b
    return x


def _round_half_away(x: float) -> int:
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def format_value(x: float, decimals: int) -> str:
    """One full-profile field as the firmware prints it (module docstring's rule).

    Parameters
    ----------
    x : float
        The value, in the field's unit.
    decimals : int
        Digits after the point, 0..6.

    Returns
    -------
    str
        e.g. ``format_value(-0.01234, 4) == "-0.0123"``.
    """
    x = float(x)
    if not abs(x) * 10**decimals < 2 * _LONG_LIMIT:  # also NaN; spares float32 an overflow
        return "nan"
    scaled = x if decimals == 0 else float(_F32(x) * _F32(10**decimals))
    if not math.isfinite(scaled) or abs(scaled) >= _LONG_LIMIT:
        return "nan"
    n = _round_half_away(scaled)
    if decimals == 0:
        return str(n)
    scale = 10**decimals
    sign = "-" if n < 0 else ""
    whole, frac = divmod(abs(n), scale)
    return f"{sign}{whole}.{frac:0{decimals}d}"


def format_arduino_float(x: float, digits: int = BASIC_DECIMALS) -> str:
    """``Print::printFloat(x, digits)`` of the Arduino core on an AVR (single precision)."""
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf"
    number = _F32(x)
    if number > _ARDUINO_OVF or number < -_ARDUINO_OVF:
        return "ovf"
    sign = ""
    if number < 0:
        sign = "-"
        number = -number
    rounding = _F32(0.5)
    for _ in range(digits):
        rounding = rounding / _F32(10.0)
    number = number + rounding
    int_part = int(number)
    remainder = number - _F32(int_part)
    out = [sign, str(int_part)]
    if digits > 0:
        out.append(".")
    for _ in range(digits):
        remainder = remainder * _F32(10.0)
        digit = int(remainder)
        out.append(str(digit))
        remainder = remainder - _F32(digit)
    return "".join(out)


def format_basic(height_m: float, w_mps: float) -> bytes:
    """A basic-profile line, ``height,W\\r\\n`` (thesis A.4: ``Serial.print`` defaults).

    Parameters
    ----------
    height_m : float
        Range-finder height [m].
    w_mps : float
        Vertical speed [m/s], positive down.
    """
    text = f"{format_arduino_float(height_m)},{format_arduino_float(w_mps)}"
    return text.encode("ascii") + LINE_END


def _check_fields(fields: Sequence[str]) -> tuple[str, ...]:
    names = tuple(fields)
    if not names:
        raise ProtocolError("a #fields line needs at least one field name")
    for name in names:
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise ProtocolError(f"field name {name!r} is not an identifier")
    if len(set(names)) != len(names):
        raise ProtocolError(f"field names repeat: {', '.join(names)}")
    return names


def format_fields_header(fields: Sequence[str] = FULL_FIELDS) -> bytes:
    """The ``#fields,<name>,...*HH\\r\\n`` line that announces the data lines' order."""
    body = ",".join((FIELDS_PREFIX, *_check_fields(fields))).encode("ascii")
    return body + b"*" + f"{checksum(body):02X}".encode("ascii") + LINE_END


def format_full(
    values: Sequence[float] | Mapping[str, float],
    fields: Sequence[str] = FULL_FIELDS,
    decimals: Mapping[str, int] | None = None,
) -> bytes:
    """A full-profile data line with its ``*HH`` checksum and ``\\r\\n``.

    Parameters
    ----------
    values : sequence of float or mapping of name to float
        One value per field, in the fields' units (PROTOCOL.md).
    fields : sequence of str
        The field order of the last ``#fields`` line.
    decimals : mapping of str to int, optional
        Decimals per field; :data:`FIELD_DECIMALS` by default.

    Returns
    -------
    bytes
        e.g. ``b"20,0,0.0012,...,0.500*5C\\r\\n"``.
    """
    decimals = FIELD_DECIMALS if decimals is None else decimals
    if isinstance(values, Mapping):
        missing = [name for name in fields if name not in values]
        if missing:
            raise ProtocolError(f"no value for field(s) {', '.join(missing)}")
        seq = [values[name] for name in fields]
    else:
        seq = list(values)
    if len(seq) != len(fields):
        raise ProtocolError(f"{len(seq)} values for {len(fields)} fields")
    parts = []
    for name, value in zip(fields, seq, strict=True):
        if name not in decimals:
            raise ProtocolError(f"no decimals known for field {name!r}")
        parts.append(format_value(value, decimals[name]))
    body = ",".join(parts).encode("ascii")
    return body + b"*" + f"{checksum(body):02X}".encode("ascii") + LINE_END


@dataclass(frozen=True)
class BasicTelemetry:
    """A basic-profile line: ``height_m`` [m] and ``w_mps`` [m/s, positive down]."""

    height_m: float
    w_mps: float


@dataclass(frozen=True)
class FullTelemetry:
    """A full-profile line: ``values`` maps field name to value (units of PROTOCOL.md)."""

    values: dict[str, float]
    fields: tuple[str, ...]


@dataclass(frozen=True)
class FieldsHeader:
    """A ``#fields`` line: the order of the data lines that follow."""

    fields: tuple[str, ...]


@dataclass(frozen=True)
class StatusLine:
    """Text from the firmware that is not telemetry, e.g. ``Calculating offset``."""

    text: str


@dataclass(frozen=True)
class Rejected:
    """A line not taken as data; ``reason`` is one of :data:`REJECT_REASONS`."""

    reason: str
    line: bytes


Parsed = BasicTelemetry | FullTelemetry | FieldsHeader | StatusLine | Rejected


class LineSplitter:
    """Streaming splitter: bytes in any chunks in, lines out (without ``\\r\\n`` or ``\\n``).

    Empty lines are skipped. A line longer than ``max_line`` is cut: its first
    ``max_line + 1`` bytes come out at once (so the parser rejects it as ``too_long``) and
    the rest is discarded up to the next line end; ``too_long`` counts such lines.
    """

    def __init__(self, max_line: int = DEFAULT_MAX_LINE) -> None:
        if max_line < 1:
            raise ProtocolError(f"max_line must be at least 1, got {max_line}")
        self.max_line = max_line
        self.lines = 0
        self.too_long = 0
        self._buf = bytearray()
        self._discarding = False

    def feed(self, data: bytes) -> list[bytes]:
        """Split the next chunk; returns the lines it completed."""
        out: list[bytes] = []
        start = 0
        n = len(data)
        while start < n:
            end = data.find(b"\n", start)
            piece = data[start:] if end < 0 else data[start:end]
            if self._discarding:
                if end >= 0:
                    self._discarding = False
            else:
                self._buf += piece
                if len(self._buf) > self.max_line + 1 or (
                    len(self._buf) > self.max_line and not self._buf.endswith(b"\r")
                ):
                    out.append(bytes(self._buf[: self.max_line + 1]))
                    self.too_long += 1
                    self._buf.clear()
                    self._discarding = end < 0
                elif end >= 0:
                    line = bytes(self._buf[:-1] if self._buf.endswith(b"\r") else self._buf)
                    self._buf.clear()
                    if line:
                        out.append(line)
            if end < 0:
                break
            start = end + 1
        self.lines += len(out)
        return out


def _parse_number(text: str, pattern: re.Pattern[str]) -> float | None:
    return float(text) if pattern.fullmatch(text) else None


class TelemetryParser:
    """Classifies telemetry lines (module docstring) and counts the rejected by reason.

    Attributes
    ----------
    fields : tuple of str
        The field order in force (:data:`FULL_FIELDS` until a ``#fields`` line).
    rejected : dict of str to int
        Rejected lines per reason, every reason of :data:`REJECT_REASONS` present.
    accepted : dict of str to int
        Lines taken, per kind: ``basic``, ``full``, ``header``, ``status``.
    """

    def __init__(self, max_line: int = DEFAULT_MAX_LINE) -> None:
        self.max_line = max_line
        self.fields: tuple[str, ...] = FULL_FIELDS
        self.rejected: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)
        self.accepted: dict[str, int] = dict.fromkeys(("basic", "full", "header", "status"), 0)

    def _reject(self, reason: str, line: bytes) -> Rejected:
        self.rejected[reason] += 1
        return Rejected(reason, line)

    def parse(self, line: bytes) -> Parsed:
        """Classify one line (a trailing line end is ignored); never raises on any bytes."""
        line = bytes(line).rstrip(b"\r\n")
        if len(line) > self.max_line:
            return self._reject("too_long", line)
        if not _PRINTABLE.issuperset(line):
            return self._reject("non_ascii", line)
        text = line.decode("ascii")
        if text.startswith(FIELDS_PREFIX + ","):
            return self._parse_header(text, line)
        if text[:1] and text[0] in "0123456789-.":
            if "*" in text:
                return self._parse_full(text, line)
            return self._parse_basic(text.split(","), line)
        parts = text.split(",")
        if len(parts) == 2 and any(p.strip() in _ARDUINO_WORDS for p in parts):
            return self._reject("not_a_number", line)
        self.accepted["status"] += 1
        return StatusLine(text)

    def _split_checksum(self, text: str) -> tuple[str, bool] | None:
        body, star, hh = text.rpartition("*")
        if not star or "*" in body or not _HEX2.fullmatch(hh):
            return None
        return body, checksum(body.encode("ascii")) == int(hh, 16)

    def _parse_header(self, text: str, line: bytes) -> Parsed:
        checked = "*" in text
        if checked:
            split = self._split_checksum(text)
            if split is None or not split[1]:
                return self._reject("checksum", line)
            text = split[0]
        try:
            names = _check_fields(text.split(",")[1:])
        except ProtocolError:
            return self._reject("bad_header", line)
        if not checked and not all(name in FIELD_DECIMALS for name in names):
            return self._reject("bad_header", line)
        self.fields = names
        self.accepted["header"] += 1
        return FieldsHeader(names)

    def _parse_full(self, text: str, line: bytes) -> Parsed:
        checked = self._split_checksum(text)
        if checked is None or not checked[1]:
            return self._reject("checksum", line)
        parts = checked[0].split(",")
        if len(parts) != len(self.fields):
            return self._reject("field_count", line)
        values = {}
        for name, part in zip(self.fields, parts, strict=True):
            number = _parse_number(part, _FULL_NUMBER)
            if number is None:
                return self._reject("not_a_number", line)
            values[name] = number
        self.accepted["full"] += 1
        return FullTelemetry(values, self.fields)

    def _parse_basic(self, parts: list[str], line: bytes) -> Parsed:
        if len(parts) != len(BASIC_FIELDS):
            return self._reject("field_count", line)
        numbers = [_parse_number(p, _BASIC_NUMBER) for p in parts]
        if numbers[0] is None or numbers[1] is None:
            return self._reject("not_a_number", line)
        self.accepted["basic"] += 1
        return BasicTelemetry(numbers[0], numbers[1])


@dataclass
class TelemetryDecoder:
    """A :class:`LineSplitter` and a :class:`TelemetryParser` in one: bytes in, lines out."""

    max_line: int = DEFAULT_MAX_LINE
    splitter: LineSplitter = field(init=False)
    parser: TelemetryParser = field(init=False)

    def __post_init__(self) -> None:
        self.splitter = LineSplitter(self.max_line)
        self.parser = TelemetryParser(self.max_line)

    def feed(self, data: bytes) -> list[Parsed]:
        """Split and parse the next chunk; never raises on any bytes."""
        return [self.parser.parse(line) for line in self.splitter.feed(data)]

    @property
    def rejected(self) -> dict[str, int]:
        """Rejected lines per reason (too-long lines included)."""
        return dict(self.parser.rejected)
