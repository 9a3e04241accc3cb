"""The firmware capability table: complete, one name list, and true of the firmware twin."""

from __future__ import annotations

import math
from typing import get_args

import pytest

from quadgs.protocol.errors import ProtocolError
from quadgs.protocol.firmwares import (
    TABLE,
    TWIN_FIRMWARES,
    VEHICLE_FIRMWARES,
    WIRE_FIRMWARES,
    FirmwareName,
    WireFirmware,
    capabilities,
)
from quadgs.protocol.uplink import PROFILE_BASIC, PROFILE_FULL, Var, encode
from quadgs.simulator import firmware as fw
from quadgs.simulator.vehicle import SimulatedVehicle


def test_the_name_lists_are_the_table_and_its_literal_types():
    assert set(TABLE) == set(VEHICLE_FIRMWARES) == set(get_args(FirmwareName))
    assert set(WIRE_FIRMWARES) == set(get_args(WireFirmware))
    assert all(TABLE[name].wire == name for name in WIRE_FIRMWARES)
    assert all(TABLE[name].name == name for name in TABLE)
    assert {f.wire for f in TABLE.values()} == set(WIRE_FIRMWARES)
    assert fw.FIRMWARES == TWIN_FIRMWARES == ("thesis", "v2")


def test_an_unknown_firmware_is_named_with_the_known_ones():
    with pytest.raises(ProtocolError, match=r"unknown firmware 'v3' \(known: thesis, v2, avr\)"):
        capabilities("v3")


def _booted(name: str) -> SimulatedVehicle:
    """The twin past its boot (the thesis's calibration takes about a minute), one tick in."""
    vehicle = SimulatedVehicle(name)
    while vehicle.ticks < 1:
        vehicle.step()
    return vehicle


@pytest.mark.parametrize("name", TWIN_FIRMWARES)
def test_the_table_says_what_the_twin_does(name):
    caps = capabilities(name)
    vehicle = _booted(name)
    state = vehicle.firmware_state
    # ARM: without it the motors are commanded from the first tick.
    assert fw.firmware_armed(state) is not caps.has_arm
    # A roll packet, alone in a tick: the missing ``break`` moves the pitch setpoint too.
    vehicle.receive(encode(Var.ROLL, 127 + 50))
    vehicle.step()
    _, theta_ref, _ = fw.firmware_setpoints(state)
    assert (abs(theta_ref) > math.radians(1.0)) is caps.roll_sets_pitch
    # Telemetry settable: VAR 6 switches the profile.
    before = fw.firmware_profile(state)
    other = PROFILE_BASIC if before == PROFILE_FULL else PROFILE_FULL
    vehicle.receive(encode(Var.PROFILE, other))
    for _ in range(3):
        vehicle.step()
    assert (fw.firmware_profile(state) == other) is caps.telemetry_settable
    # Packets per tick: three heights in one tick; only the first is read by a one-per-tick
    # firmware, so the last one given is in use only where every packet is handled.
    vehicle.receive(encode(Var.HEIGHT, 254) + encode(Var.HEIGHT, 200) + encode(Var.HEIGHT, 127))
    vehicle.step()
    *_, h_ref_m = fw.firmware_setpoints(state)
    last_read = h_ref_m == pytest.approx(0.5, abs=1e-3)
    assert last_read is (caps.packets_per_tick is None)
