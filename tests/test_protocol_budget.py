"""Link budget: bytes per second and the divider that keeps a link under 80 %."""

from __future__ import annotations

import pytest

from quadgs.protocol.budget import bytes_per_second, divider_for_baud, line_bytes, link_use
from quadgs.protocol.downlink import format_fields_header
from quadgs.protocol.errors import ProtocolError


def test_line_lengths_are_the_formatters_worst_case():
    assert line_bytes("basic") == len(b"-10.00,-10.00\r\n")
    assert 140 <= line_bytes("full") <= 150  # PROTOCOL.md: "about 145 bytes"


def test_bytes_per_second_counts_the_header_every_5_s():
    assert bytes_per_second("basic", 50) == 50 * line_bytes("basic")
    header = len(format_fields_header())
    assert bytes_per_second("full", 50) == pytest.approx(50 * line_bytes("full") + header / 5)
    assert bytes_per_second(1, 10) == bytes_per_second("full", 10)


def test_full_profile_at_50_hz_needs_115200_baud():
    # PROTOCOL.md: 50 Hz of the full profile needs 115200 baud
    assert link_use(57600, bytes_per_second("full", 50)) > 0.8
    assert link_use(115200, bytes_per_second("full", 50)) <= 0.8
    assert divider_for_baud(115200, "full") == 1


def test_divider_is_the_smallest_that_fits():
    for baud in (9600, 19200, 38400, 57600):
        d = divider_for_baud(baud, "full")
        assert link_use(baud, bytes_per_second("full", 50 / d)) <= 0.8
        assert d == 1 or link_use(baud, bytes_per_second("full", 50 / (d - 1))) > 0.8
    assert divider_for_baud(9600, "basic") == 1  # the thesis: basic at 50 Hz on 9600 baud
    assert divider_for_baud(1200, "basic") > 1


def test_refusals():
    with pytest.raises(ProtocolError, match="does not fit in 80% of 300 baud"):
        divider_for_baud(300, "full")
    with pytest.raises(ProtocolError, match="unknown telemetry profile 'fast'"):
        bytes_per_second("fast", 50)
    with pytest.raises(ProtocolError, match="baud rate must be positive"):
        link_use(0, 10)
