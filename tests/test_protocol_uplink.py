"""The uplink codec: packets, mappings, the streaming decoder and both firmwares' decoding."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from quadgs.protocol.errors import ProtocolError
from quadgs.protocol.uplink import (
    START_BYTE,
    Packet,
    Setpoints,
    UplinkDecoder,
    Var,
    apply_setpoint,
    axis_to_value,
    divider_packet,
    encode,
    height_ref_to_value,
    kill_packet,
    pitch_ref_to_value,
    profile_packet,
    roll_ref_to_value,
    value_to_axis,
    value_to_d,
    value_to_height_ref,
)

byte_below_255 = st.integers(0, 254)
packets = st.builds(Packet, byte_below_255, byte_below_255)
packet_lists = st.lists(packets, max_size=40)


def reference_scan(stream: bytes) -> list[Packet]:
    """The decoder's specification: every 255 followed by two bytes below 255, in order."""
    return [
        Packet(stream[i + 1], stream[i + 2])
        for i in range(len(stream) - 2)
        if stream[i] == START_BYTE and stream[i + 1] != START_BYTE and stream[i + 2] != START_BYTE
    ]


def feed_in_chunks(decoder: UplinkDecoder, stream: bytes, cuts: list[int]) -> list[Packet]:
    out: list[Packet] = []
    bounds = sorted({min(c, len(stream)) for c in cuts} | {0, len(stream)})
    for a, b in itertools.pairwise(bounds):
        out += decoder.feed(stream[a:b])
    return out


def test_packet_bytes_and_a_table_of_refusals():
    assert encode(Var.ROLL, 200) == b"\xff\x01\xc8"
    assert Packet(3, 254).to_bytes() == bytes([255, 3, 254])
    for var, value, message in [
        (255, 0, r"VAR must be an integer in 0\.\.254, got 255"),
        (1, 255, r"VALUE must be an integer in 0\.\.254, got 255"),
        (-1, 0, r"VAR must be an integer in 0\.\.254, got -1"),
    ]:
        with pytest.raises(ProtocolError, match=message):
            encode(var, value)
    with pytest.raises(ProtocolError, match=r"divider must be an integer in 1\.\.50, got 51"):
        divider_packet(51)
    with pytest.raises(ProtocolError, match="profile must be 0"):
        profile_packet(2)
    with pytest.raises(ProtocolError, match="finite"):
        axis_to_value(math.nan)
    assert isinstance(ProtocolError("x"), ValueError)


def test_axis_mapping_ends_middle_and_half_up_rounding():
    assert [axis_to_value(a) for a in (-1.0, 0.0, 1.0, 0.5, -0.5, 3.0)] == [
        0,
        127,
        254,
        191,
        64,
        254,
    ]
    assert value_to_axis(254) == 1.0 and value_to_axis(0) == -1.0
    assert value_to_d(254) == pytest.approx(10.0) and value_to_d(0) == pytest.approx(-10.0)


@given(st.integers(0, 254))
def test_value_axis_value_round_trip(value):
    assert axis_to_value(value_to_axis(value)) == value


def test_height_mapping_matches_the_firmware_formula():
    # PROTOCOL.md: D = (VALUE-127)/12.7, Throttle = -D/100*5, h_ref = 0.5 + Throttle
    assert height_ref_to_value(0.0) == 254
    assert height_ref_to_value(1.0) == 0
    assert height_ref_to_value(0.5) == 127
    for value in (0, 17, 127, 200, 254):
        d = (value - 127) / 12.7
        assert value_to_height_ref(value) == pytest.approx(0.5 + (-d / 100 * 5))


@given(st.floats(0.0, 1.0))
def test_height_round_trip_within_one_value_step(h_m):
    # one VALUE step is 1/12.7 of D, i.e. 1/254 m of height
    assert abs(value_to_height_ref(height_ref_to_value(h_m)) - h_m) <= 0.5 / 254 + 1e-12


@given(st.integers(0, 254))
def test_height_value_round_trip_exact(value):
    assert height_ref_to_value(value_to_height_ref(value)) == value


def test_angle_setpoints_invert_through_each_firmware():
    roll = math.radians(4.0)
    p = Packet(Var.ROLL, roll_ref_to_value(roll))
    s = apply_setpoint(Setpoints(), p, "v2")
    assert s.roll_ref_rad == pytest.approx(roll, abs=math.radians(0.5 / 12.7))
    assert s.pitch_ref_rad == 0.0
    pitch = math.radians(-3.0)
    s = apply_setpoint(s, Packet(Var.PITCH, pitch_ref_to_value(pitch)), "v2")
    assert s.pitch_ref_rad == pytest.approx(pitch, abs=math.radians(0.5 / 12.7))


def test_thesis_firmware_missing_break_sets_pitch_from_a_roll_packet():
    before = Setpoints(roll_ref_rad=0.0, pitch_ref_rad=0.05, throttle_m=0.1)
    roll_packet = Packet(Var.ROLL, 254)  # D = +10: +10 deg roll
    thesis = apply_setpoint(before, roll_packet, "thesis")
    v2 = apply_setpoint(before, roll_packet, "v2")
    assert thesis.roll_ref_rad == pytest.approx(math.radians(10))
    assert thesis.pitch_ref_rad == pytest.approx(-math.radians(10))
    assert v2.roll_ref_rad == pytest.approx(math.radians(10))
    assert v2.pitch_ref_rad == 0.05
    assert thesis.throttle_m == v2.throttle_m == 0.1
    h = apply_setpoint(before, Packet(Var.HEIGHT, 254), "thesis")
    assert h.height_ref_m == pytest.approx(0.0) and h.pitch_ref_rad == 0.05
    assert apply_setpoint(before, Packet(Var.MOTORS, 0), "v2") == before
    assert apply_setpoint(before, Packet(99, 5), "thesis") == before
    with pytest.raises(ProtocolError, match="unknown firmware 'v3'"):
        apply_setpoint(before, roll_packet, "v3")


@given(packet_lists, st.lists(st.integers(0, 200), max_size=10))
def test_valid_stream_decodes_exactly_in_any_chunking(sent, cuts):
    stream = b"".join(p.to_bytes() for p in sent)
    decoder = UplinkDecoder()
    assert feed_in_chunks(decoder, stream, cuts) == sent
    assert decoder.dropped_bytes == 0 and decoder.packets == len(sent) and decoder.pending == 0


@given(st.binary(max_size=300), st.lists(st.integers(0, 300), max_size=10))
def test_any_bytes_decode_as_the_reference_scan_and_every_byte_is_accounted(stream, cuts):
    """The defining property: the decoder yields exactly the 255,a,b (a,b<255) triples."""
    decoder = UplinkDecoder()
    out = feed_in_chunks(decoder, stream, cuts)
    assert out == reference_scan(stream)
    assert 3 * decoder.packets + decoder.dropped_bytes + decoder.pending == len(stream)


@given(st.binary(max_size=60), packet_lists, st.lists(st.integers(0, 200), max_size=8))
def test_back_in_step_at_the_first_packet_after_garbage(garbage, sent, cuts):
    """Whatever garbage came first, every packet sent after it comes out, unchanged.

    Garbage can itself contain 255,a,b triples: those are indistinguishable from packets
    (the uplink has no checksum) and come out first; nothing sent is lost or altered.
    """
    stream = garbage + b"".join(p.to_bytes() for p in sent)
    out = feed_in_chunks(UplinkDecoder(), stream, cuts)
    assert out[len(out) - len(sent) :] == sent
    assert out[: len(out) - len(sent)] == reference_scan(garbage)


@given(packet_lists, st.data())
def test_deleted_bytes_invent_a_packet_only_by_losing_a_start_byte(sent, data):
    """Lost bytes (truncation, dropped bytes). Every packet whose three bytes arrived comes
    out. A packet that was not sent (a start byte followed by bytes of the next packet) needs
    the next packet's start byte lost too: there are at most as many as start bytes lost,
    and none when only VAR/VALUE bytes are lost."""
    stream = b"".join(p.to_bytes() for p in sent)
    keep = data.draw(st.lists(st.booleans(), min_size=len(stream), max_size=len(stream)))
    received = bytes(b for b, k in zip(stream, keep, strict=True) if k)
    out = UplinkDecoder().feed(received)
    assert out == reference_scan(received)
    intact = [p for i, p in enumerate(sent) if all(keep[3 * i : 3 * i + 3])]
    lost_starts = sum(1 for i in range(len(sent)) if not keep[3 * i])
    it = iter(out)
    assert all(any(q == p for q in it) for p in intact)
    assert len(out) - len(intact) <= lost_starts


@given(packet_lists, st.data())
def test_dropped_var_or_value_bytes_never_invent_a_packet(sent, data):
    stream = b"".join(p.to_bytes() for p in sent)
    keep = [
        True if i % 3 == 0 else data.draw(st.booleans(), label=f"keep byte {i}")
        for i in range(len(stream))
    ]
    received = bytes(b for b, k in zip(stream, keep, strict=True) if k)
    intact = [p for i, p in enumerate(sent) if all(keep[3 * i : 3 * i + 3])]
    assert UplinkDecoder().feed(received) == intact


@given(packet_lists, st.data())
def test_bit_flips_leave_every_untouched_packet_and_invent_only_255_triples(sent, data):
    """A flipped bit can turn a byte into 255 (a false start) or change a VAR/VALUE (not
    detectable without a checksum). What holds: every packet whose three bytes were not
    touched comes out, in order, and every packet out is a 255,a,b triple of the received
    bytes."""
    stream = bytearray(b"".join(p.to_bytes() for p in sent))
    flips = data.draw(
        st.lists(st.tuples(st.integers(0, max(0, len(stream) - 1)), st.integers(0, 7)), max_size=6)
    )
    touched = set()
    for pos, bit in flips:
        if stream:
            stream[pos] ^= 1 << bit
            touched.add(pos // 3)
    out = UplinkDecoder().feed(bytes(stream))
    assert out == reference_scan(bytes(stream))
    untouched = [p for i, p in enumerate(sent) if i not in touched]
    it = iter(out)
    assert all(any(q == p for q in it) for p in untouched)  # a subsequence, in order


def test_kill_packet_survives_a_noisy_line():
    noise = bytes([255, 1, 255, 255, 7, 255])
    out = UplinkDecoder().feed(noise + kill_packet())
    assert out[-1] == Packet(Var.MOTORS, 0)
