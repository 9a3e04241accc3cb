"""The vehicle's one-controller rule as bookkeeping (no zenoh: ControlGate is pure)."""

from __future__ import annotations

from quadgs.protocol.control_gate import TOKEN_GRACE_S, ControlGate
from quadgs.protocol.uplink import MOTORS_ARM, MOTORS_KILL, Var, encode, height_ref_to_value

SETPOINTS = encode(Var.ROLL, 100) + encode(Var.HEIGHT, height_ref_to_value(0.8))
KILL = encode(Var.MOTORS, MOTORS_KILL)
STICK_DOWN = encode(Var.HEIGHT, height_ref_to_value(0.0))


def test_the_first_claim_wins_and_only_an_explicit_take_moves_control():
    gate = ControlGate()
    assert gate.claim("A", take=False, now_s=0.0).granted
    refused = gate.claim("B", take=False, now_s=0.1)
    assert not refused.granted and refused.holder == "A" and "A holds" in refused.reason
    taken = gate.claim("B", take=True, now_s=0.2)
    assert taken.granted and taken.holder == "B" and "from station A" in taken.reason
    assert not gate.release("A").granted  # A no longer holds it: nothing to let go
    assert gate.release("B").granted and gate.holder is None


def test_only_the_holder_commands_and_anyone_kills_in_any_chunking():
    gate = ControlGate()
    assert gate.filter("B", SETPOINTS, 0.0) == SETPOINTS  # nobody holds: as before arbitration
    gate.claim("A", take=False, now_s=0.0)
    gate.token("A", True)
    assert gate.filter("A", SETPOINTS, 0.1) == SETPOINTS
    assert gate.filter("B", SETPOINTS + encode(Var.MOTORS, MOTORS_ARM), 0.1) == b""
    assert gate.filter(None, SETPOINTS, 0.1) == b""  # a station that names itself not
    stream = SETPOINTS + KILL + STICK_DOWN
    passed = b"".join(gate.filter("B", stream[i : i + 2], 0.2) for i in range(0, len(stream), 2))
    assert passed == KILL + STICK_DOWN
    assert gate.dropped_packets == 2 + 3 + 2 and gate.foreign_kills == 2


def test_the_stick_down_height_is_a_kill_only_where_the_firmware_has_no_other():
    for has_kill, passed in ((True, KILL), (False, STICK_DOWN), (None, KILL + STICK_DOWN)):
        gate = ControlGate(has_kill)
        gate.claim("A", take=False, now_s=0.0)
        assert gate.filter("B", KILL + STICK_DOWN, 0.0) == passed


def test_a_holder_goes_with_its_token_or_when_its_token_never_came():
    gate = ControlGate()
    gate.claim("A", take=False, now_s=0.0)
    gate.token("A", True)
    assert gate.state(10.0) == "A"  # its token is held: no lease runs out
    assert gate.token("A", False) and gate.holder is None
    gate.claim("B", take=False, now_s=20.0)
    assert gate.state(20.0 + TOKEN_GRACE_S / 2) == "B"
    assert gate.state(20.0 + TOKEN_GRACE_S * 1.5) is None  # B died between claim and token
    assert not gate.token("C", False)  # someone else's token going changes nothing
