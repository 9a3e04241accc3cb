"""Defined once in Python: the telemetry field list and the twin's slot layout.

The C headers (qg_fields.h, qg_params.h, qg_state.h) and the twin's constants follow them.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import pytest

from quadgs.protocol.downlink import FULL_FIELDS, FullTelemetry, TelemetryDecoder
from quadgs.protocol.uplink import PROFILE_FULL, Var, encode
from quadgs.simulator import firmware as fw
from quadgs.simulator import firmware_layout as layout
from quadgs.simulator.vehicle import SimulatedVehicle

GENERATOR = Path(__file__).resolve().parents[1] / "tools" / "gen_firmware_layout.py"


def _generator():
    spec = importlib.util.spec_from_file_location("gen_firmware_layout", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


gen = _generator()


def test_the_generated_files_are_current(capsys):
    code = gen.main(["--check"])
    assert code == 0, capsys.readouterr().out


def test_a_changed_field_list_makes_them_stale():
    moved = (FULL_FIELDS[1], FULL_FIELDS[0], *FULL_FIELDS[2:])
    assert gen.c_header(moved) != gen.C_HEADER.read_text()
    source = gen.TWIN.read_text()
    assert gen.with_twin_block(source, gen.twin_block(moved)) != source


def test_a_changed_slot_layout_makes_them_stale():
    # swapping two float parameters changes the C struct and the twin's numbers alike
    slots = layout.FLOAT_PARAMS.slots
    swapped = dataclasses.replace(layout.FLOAT_PARAMS, slots=(slots[1], slots[0], *slots[2:]))
    assert gen.c_params((swapped, layout.INT_PARAMS)) != gen.C_PARAMS.read_text()
    source = gen.TWIN.read_text()
    arrays = (swapped, *layout.ARRAYS[1:])
    assert gen.with_twin_block(source, gen.twin_block(arrays=arrays)) != source


def test_a_changed_state_slot_makes_qg_state_stale():
    # the C struct names every state slot: a renamed or reordered slot changes it
    slots = layout.INT_STATE.slots
    swapped = dataclasses.replace(layout.INT_STATE, slots=(slots[1], slots[0], *slots[2:]))
    assert gen.c_state((layout.FLOAT_STATE, swapped)) != gen.C_STATE.read_text()
    renamed = dataclasses.replace(slots[0], c_name="phase")
    renamed_state = dataclasses.replace(layout.INT_STATE, slots=(renamed, *slots[1:]))
    arrays = (layout.FLOAT_STATE, renamed_state)
    assert "int32_t phase;" in gen.c_state(arrays)


def test_every_state_slot_has_a_c_field():
    for array in (layout.FLOAT_STATE, layout.INT_STATE):
        names = [slot.c_name for slot in array.slots]
        assert None not in names and len(set(names)) == len(names), array.field
        for slot in array.slots:
            assert f" {slot.c_name}" in gen.C_STATE.read_text(), slot.name


def test_the_twins_slot_numbers_are_the_layouts():
    for array in layout.ARRAYS:
        state_array = getattr(fw.new_firmware_state("v2"), array.field)
        assert state_array.size == array.size == getattr(fw, array.size_name)
        ends = [0]
        for name, index, slot in layout.numbered(array):
            assert getattr(fw, name) == index == ends[-1], name
            ends.append(index + slot.count)
        assert ends[-1] == array.size


def test_the_twins_indices_name_its_values():
    assert len(FULL_FIELDS) == fw.FULL_FIELD_COUNT
    for i, name in enumerate(FULL_FIELDS):
        assert getattr(fw, f"_TEL_{name.upper()}") == i
    # The values written at those indices are the fields they name: three setpoints of
    # different sizes come back under their own names in the line the twin prints.
    vehicle = SimulatedVehicle("v2")
    setpoints = encode(Var.ROLL, 152) + encode(Var.PITCH, 100) + encode(Var.HEIGHT, 200)
    vehicle.receive(encode(Var.PROFILE, PROFILE_FULL) + setpoints)
    decoder, lines = TelemetryDecoder(), []
    for _ in range(50):  # 1 s of ticks
        downlink, _ = vehicle.step()
        lines += [item for item in decoder.feed(downlink) if isinstance(item, FullTelemetry)]
    assert len(lines) >= 2, "the twin sent no full-profile lines"
    phi_ref, theta_ref, h_ref = fw.firmware_setpoints(vehicle.firmware_state)
    line = lines[-1].values
    assert line["phi_ref"] == pytest.approx(phi_ref, abs=1e-4) and phi_ref > 0.03
    assert line["theta_ref"] == pytest.approx(theta_ref, abs=1e-4) and theta_ref > 0.03
    assert line["z_ref"] == pytest.approx(h_ref, abs=1e-3) and 0.1 < h_ref < 0.3
