"""Telemetry lines: formatting rules, the splitter, the parser and what corruption does."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadgs.protocol.downlink import (
    DEFAULT_MAX_LINE,
    FIELD_DECIMALS,
    FULL_FIELDS,
    BasicTelemetry,
    FieldsHeader,
    FullTelemetry,
    LineSplitter,
    Rejected,
    StatusLine,
    TelemetryDecoder,
    TelemetryParser,
    checksum,
    format_arduino_float,
    format_basic,
    format_fields_header,
    format_full,
    format_value,
)
from quadgs.protocol.errors import ProtocolError

# realistic magnitudes per field: what a flight produces
RANGES = {
    "t_ms": (0, 10_000_000),
    "armed": (0, 1),
    "phi": (-3.2, 3.2),
    "theta": (-1.6, 1.6),
    "psi": (-3.2, 3.2),
    "z": (-0.5, 5.0),
    "w": (-5.0, 5.0),
    "p": (-20.0, 20.0),
    "q": (-20.0, 20.0),
    "r": (-20.0, 20.0),
    "ax": (-40.0, 40.0),
    "ay": (-40.0, 40.0),
    "az": (-40.0, 40.0),
    "heading": (0, 359),
    "pwm1": (0, 2000),
    "pwm2": (0, 2000),
    "pwm3": (0, 2000),
    "pwm4": (0, 2000),
    "phi_ref": (-0.2, 0.2),
    "theta_ref": (-0.2, 0.2),
    "z_ref": (0.0, 1.0),
}


def field_value(name: str) -> st.SearchStrategy[float]:
    lo, hi = RANGES[name]
    if FIELD_DECIMALS[name] == 0:
        return st.integers(int(lo), int(hi)).map(float)
    return st.floats(lo, hi, allow_nan=False)


full_values = st.tuples(*(field_value(n) for n in FULL_FIELDS)).map(list)
basic_values = st.tuples(st.floats(-9.99, 9.99), st.floats(-9.99, 9.99))


def split_lines(data: bytes, cuts: list[int]) -> list:
    decoder = TelemetryDecoder()
    out = []
    bounds = sorted({min(c, len(data)) for c in cuts} | {0, len(data)})
    for a, b in itertools.pairwise(bounds):
        out += decoder.feed(data[a:b])
    return out


def test_format_rules_table():
    for x, decimals, text in [
        (-0.01234, 4, "-0.0123"),
        (0.00005, 4, "0.0001"),  # half away from zero
        (-0.00005, 4, "-0.0001"),
        (-0.00004, 4, "0.0000"),  # never "-0.0000"
        (1.0, 3, "1.000"),
        (12345.6, 0, "12346"),
        (-2.5, 0, "-3"),
        (9.81, 2, "9.81"),
        (float("nan"), 3, "nan"),
        (float("inf"), 2, "nan"),
        (1e38, 4, "nan"),  # overflows float32 times 10^4
        (100000.0, 4, "100000.0000"),
        (214749.0, 4, "nan"),  # over 2^31 / 10^4: beyond a 32-bit long
        (2.0**31, 0, "nan"),
        (-(2.0**31) + 1, 0, "-2147483647"),
    ]:
        assert format_value(x, decimals) == text, (x, decimals)


def test_arduino_print_float_table():
    # Print::printFloat on the AVR, single precision: 0.125 + 0.005f rounds below 0.13
    for x, text in [
        (0.51, "0.51"),
        (-0.03, "-0.03"),
        (-0.001, "-0.00"),
        (0.125, "0.12"),
        (1.005, "1.00"),
        (2.675, "2.68"),  # 2.6749999f + 0.005f rounds up to 2.68f
        (0.0, "0.00"),
        (123.456, "123.46"),
        (float("nan"), "nan"),
        (float("-inf"), "inf"),
        (5e9, "ovf"),
    ]:
        assert format_arduino_float(x) == text, x
    assert format_basic(0.51, -0.03) == b"0.51,-0.03\r\n"


def test_full_line_shape_checksum_and_length():
    values = [RANGES[n][1] for n in FULL_FIELDS]
    line = format_full(values)
    assert line.endswith(b"\r\n")
    body, star, hh = line[:-2].partition(b"*")
    assert star and hh == f"{checksum(body):02X}".encode()
    assert len(body.split(b",")) == 21
    assert 110 <= len(line) <= 150
    with pytest.raises(ProtocolError, match="20 values for 21 fields"):
        format_full(values[:-1])
    with pytest.raises(ProtocolError, match="no value for field"):
        format_full({"t_ms": 1})
    with pytest.raises(ProtocolError, match="no decimals known for field 'extra'"):
        format_full([1.0], fields=("extra",))


def test_checksum_is_xor_in_upper_case_hex():
    assert checksum(b"") == 0
    assert checksum(b"AB") == 0x41 ^ 0x42
    body = b"0,0," + b"0.0000," * 3 + b"0.000," * 5 + b"0.00," * 3 + b"0," * 5 + b"0.0000," * 2
    body += b"0.000"
    assert format_full([0.0] * 21) == body + f"*{checksum(body):02X}\r\n".encode()


@given(full_values)
def test_full_round_trip_is_the_rounded_value_and_the_bytes_are_stable(values):
    line = format_full(values)
    parsed = TelemetryParser().parse(line[:-2])
    assert isinstance(parsed, FullTelemetry)
    for name, x in zip(FULL_FIELDS, values, strict=True):
        assert parsed.values[name] == float(format_value(x, FIELD_DECIMALS[name]))
        assert abs(parsed.values[name] - x) <= 0.5 * 10 ** -FIELD_DECIMALS[
            name
        ] * 1.001 + 1e-6 * abs(x)
    assert format_full([parsed.values[n] for n in FULL_FIELDS]) == line


@given(basic_values)
def test_basic_round_trip(values):
    h, w = values
    line = format_basic(h, w)
    parsed = TelemetryParser().parse(line)
    assert isinstance(parsed, BasicTelemetry)
    assert abs(parsed.height_m - h) <= 0.0051 and abs(parsed.w_mps - w) <= 0.0051
    # "-0.00" (a tiny negative) reads as -0.0, which prints "0.00": equal values, not bytes
    assert TelemetryParser().parse(format_basic(parsed.height_m, parsed.w_mps)) == parsed


def test_parser_classifies_a_table_of_lines():
    good = format_full([1.0] * 21)[:-2]
    bad_sum = good[:-2] + (b"00" if not good.endswith(b"00") else b"01")
    for line, expected in [
        (b"0.51,-0.03", BasicTelemetry(0.51, -0.03)),
        (b"Calculating offset. Please wait", StatusLine("Calculating offset. Please wait")),
        (b"0.51,-0.0", Rejected("not_a_number", b"0.51,-0.0")),
        (b"0.51,-0.030.52,-0.01", Rejected("field_count", b"0.51,-0.030.52,-0.01")),
        (b"0.51", Rejected("field_count", b"0.51")),
        (b"nan,0.00", Rejected("not_a_number", b"nan,0.00")),
        (b"ovf,0.00", Rejected("not_a_number", b"ovf,0.00")),
        (bad_sum, Rejected("checksum", bad_sum)),
        (b"1,2*", Rejected("checksum", b"1,2*")),
        (b"1,2*03*03", Rejected("checksum", b"1,2*03*03")),
        (b"0.5\xff1,0.2", Rejected("non_ascii", b"0.5\xff1,0.2")),
        (b"#fields,a,a", Rejected("bad_header", b"#fields,a,a")),
        (b"#fields,1a", Rejected("bad_header", b"#fields,1a")),
        (b"#fields,t_ms,z_", Rejected("bad_header", b"#fields,t_ms,z_")),  # cut, unchecked
        (b"#fields,t_ms,z", FieldsHeader(("t_ms", "z"))),  # unchecked, known names
        (b"x" * (DEFAULT_MAX_LINE + 1), Rejected("too_long", b"x" * (DEFAULT_MAX_LINE + 1))),
    ]:
        assert TelemetryParser().parse(line) == expected, line


def test_field_count_and_not_a_number_after_the_checksum():
    body = b"1,2,3"
    line = body + f"*{checksum(body):02X}".encode()
    assert TelemetryParser().parse(line).reason == "field_count"
    body = b"1," + b"0," * 19 + b"1e5"
    line = body + f"*{checksum(body):02X}".encode()
    assert TelemetryParser().parse(line).reason == "not_a_number"


def test_fields_header_changes_the_order_and_is_counted():
    parser = TelemetryParser()
    assert parser.fields == FULL_FIELDS  # before any header: the full profile's order
    fields = ("t_ms", "z", "w")
    header = format_fields_header(fields)
    assert header == b"#fields,t_ms,z,w*" + f"{checksum(b'#fields,t_ms,z,w'):02X}\r\n".encode()
    assert parser.parse(header[:-2]) == FieldsHeader(fields)
    line = format_full([40, 0.5, -0.01], fields=fields)
    assert parser.parse(line) == FullTelemetry({"t_ms": 40.0, "z": 0.5, "w": -0.01}, fields)
    assert parser.parse(format_full([0.0] * 21)).reason == "field_count"
    assert parser.accepted == {"basic": 0, "full": 1, "header": 1, "status": 0}
    assert parser.rejected["field_count"] == 1
    checked = b"#fields,a,b"
    assert parser.parse(checked + f"*{checksum(checked):02X}".encode()) == FieldsHeader(("a", "b"))
    assert parser.parse(checked + b"*00").reason == "checksum"


def test_splitter_crlf_lf_empty_lines_and_over_long_lines():
    splitter = LineSplitter(max_line=10)
    assert splitter.feed(b"ab\r\ncd\n\r\n\nef") == [b"ab", b"cd"]
    assert splitter.feed(b"\r") == []
    assert splitter.feed(b"\n") == [b"ef"]
    long_line = b"0123456789ABCDEF"
    out = splitter.feed(long_line[:8]) + splitter.feed(long_line[8:] + b"\r\nok\r\n")
    assert out == [long_line[:11], b"ok"]
    assert splitter.too_long == 1
    assert splitter.feed(b"0123456789\r\n") == [b"0123456789"]  # exactly max_line fits
    decoder = TelemetryDecoder(max_line=10)
    assert [r.reason for r in decoder.feed(long_line + b"\n")] == ["too_long"]
    assert decoder.rejected["too_long"] == 1


def sent_stream(lines: list[list[float]]) -> tuple[bytes, list[dict[str, float]]]:
    out = [format_fields_header()]
    expected = []
    for values in lines:
        line = format_full(values)
        out.append(line)
        expected.append(TelemetryParser().parse(line).values)
    return b"".join(out), expected


def may_come_out(lines: list[list[float]]) -> list[dict[str, float]]:
    """What a corrupted stream of ``lines`` may yield: each line, and each remainder of a
    line that lost a first part the XOR checksum cannot see (docs/protocol.md)."""
    _, expected = sent_stream(lines)
    for values in lines:
        expected += xor_blind_remainders(format_full(values))
    return expected


def xor_blind_remainders(line: bytes) -> list[dict[str, float]]:
    """What the parser accepts of ``line`` less a prefix within its first field whose bytes
    XOR to zero (so the checksum still holds)."""
    first = line.index(b",")
    out = []
    for k in range(2, first):
        if checksum(line[:k]) == 0:
            parsed = TelemetryParser().parse(line[k:].rstrip(b"\r\n"))
            if isinstance(parsed, FullTelemetry):
                out.append(parsed.values)
    return out


def test_a_line_that_lost_bytes_the_checksum_cannot_see_is_refused_by_its_leading_zero():
    # Found by the property test below: "5500,..." split after "55" left "00,...", whose
    # checksum still held ('5' XOR '5' is 0), and it decoded as t_ms = 0.
    line = format_full([5500.0] + [0.0] * 19 + [1.0])
    lost = line[2:].rstrip(b"\r\n")
    assert lost.startswith(b"00,") and checksum(lost.split(b"*")[0]) == checksum(
        line.split(b"*")[0]
    )
    assert TelemetryParser().parse(lost).reason == "not_a_number"
    assert xor_blind_remainders(line) == []
    # What the checksum and the parser cannot tell: "12305" less "1230" reads 5.
    assert [v["t_ms"] for v in xor_blind_remainders(format_full([12305.0] + [0.0] * 20))] == [5]


def assert_only_sent_data(items: list, expected: list[dict[str, float]]) -> None:
    for item in items:
        assert not isinstance(item, BasicTelemetry), item
        if isinstance(item, FullTelemetry):
            assert item.values in expected, item


@given(st.lists(full_values, min_size=1, max_size=6), st.lists(st.integers(0, 900), max_size=10))
def test_full_stream_any_chunking_gives_every_line(lines, cuts):
    stream, expected = sent_stream(lines)
    items = split_lines(stream, cuts)
    assert [i.values for i in items if isinstance(i, FullTelemetry)] == expected


@given(st.binary(max_size=400), st.lists(st.integers(0, 400), max_size=8))
def test_random_bytes_never_raise_and_every_data_line_is_self_consistent(data, cuts):
    for item in split_lines(data, cuts):
        assert isinstance(
            item, BasicTelemetry | FullTelemetry | FieldsHeader | StatusLine | Rejected
        )
        if isinstance(item, FullTelemetry):
            assert len(item.values) == len(item.fields)


@given(st.lists(full_values, min_size=1, max_size=5), st.data())
def test_one_changed_inserted_or_deleted_byte_per_line_never_yields_unsent_data(lines, data):
    """The XOR checksum catches any single byte change, insertion or deletion in a line
    (the #fields line included); a newline inserted or deleted splits or merges lines,
    which fail on structure."""
    corrupted = []
    for line in [format_fields_header()] + [format_full(v) for v in lines]:
        line = bytearray(line)
        pos = data.draw(st.integers(0, len(line) - 1))
        kind = data.draw(st.sampled_from(["change", "insert", "delete"]))
        byte = data.draw(st.integers(0, 255))
        if kind == "change":
            line[pos] = byte if byte != line[pos] else byte ^ 0x01
        elif kind == "insert":
            line.insert(pos, byte)
        else:
            del line[pos]
        corrupted.append(bytes(line))
    assert_only_sent_data(split_lines(b"".join(corrupted), []), may_come_out(lines))


@given(st.lists(full_values, min_size=2, max_size=5), st.data())
def test_truncated_merged_and_split_lines_never_yield_unsent_data(lines, data):
    """Nothing but what was sent, or a remainder the checksum cannot see (see above)."""
    stream, _ = sent_stream(lines)
    pieces = stream.split(b"\r\n")
    out = []
    for piece in pieces:
        what = data.draw(st.sampled_from(["keep", "truncate", "merge", "split"]))
        if what == "truncate" and piece:
            piece = piece[: data.draw(st.integers(0, len(piece) - 1))]
        elif what == "split" and piece:
            k = data.draw(st.integers(0, len(piece)))
            piece = piece[:k] + b"\r\n" + piece[k:]
        out.append(piece + (b"" if what == "merge" else b"\r\n"))
    items = split_lines(b"".join(out), [])
    assert_only_sent_data(items, may_come_out(lines))


@given(
    st.lists(st.tuples(st.floats(-9.99, 9.99), st.floats(-9.99, 9.99)), min_size=1, max_size=6),
    st.data(),
)
def test_basic_lines_merged_split_or_cut_in_the_decimals_are_rejected(pairs, data):
    """Basic lines carry no check, so a changed digit passes. With single-digit integer
    parts (heights and speeds under 10), what IS caught: two lines merged, a line cut
    anywhere, a line split anywhere but right after a leading '-': none yields a basic line.
    The exception: ``-1.00,0.00`` split after its '-' leaves ``1.00,0.00``, the sign lost."""
    lines = [format_basic(h, w)[:-2] for h, w in pairs]
    stream = []
    sign_lost = []
    for index, line in enumerate(lines):
        last = index == len(lines) - 1
        what = data.draw(st.sampled_from(["split", "cut"] if last else ["merge", "split", "cut"]))
        k = data.draw(st.integers(1, len(line) - 1))
        if what == "merge":
            stream.append(line)
        elif what == "split":
            stream.append(line[:k] + b"\r\n" + line[k:] + b"\r\n")
            if k == 1 and line.startswith(b"-"):
                sign_lost.append(TelemetryParser().parse(line[1:]))
        else:
            stream.append(line[:k] + b"\r\n")
    for item in split_lines(b"".join(stream) + b"\r\n", []):
        if isinstance(item, BasicTelemetry) and item not in sign_lost:
            raise AssertionError(f"{item} from a damaged stream of {lines}")
