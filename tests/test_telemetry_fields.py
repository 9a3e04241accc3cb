"""The telemetry field list is defined once: the C header and the twin's indices follow it."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from quadgs.protocol.downlink import FULL_FIELDS, FullTelemetry, TelemetryDecoder
from quadgs.protocol.uplink import PROFILE_FULL, Var, encode
from quadgs.simulator import firmware as fw
from quadgs.simulator.vehicle import SimulatedVehicle

GENERATOR = Path(__file__).resolve().parents[1] / "tools" / "gen_telemetry_fields.py"


def _generator():
    spec = importlib.util.spec_from_file_location("gen_telemetry_fields", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_generated_files_are_current(capsys):
    gen = _generator()
    code = gen.main(["--check"])
    assert code == 0, capsys.readouterr().out


def test_a_changed_field_list_makes_them_stale():
    gen = _generator()
    moved = (FULL_FIELDS[1], FULL_FIELDS[0], *FULL_FIELDS[2:])
    assert gen.c_header(moved) != gen.C_HEADER.read_text()
    source = gen.TWIN.read_text()
    assert gen.with_twin_block(source, gen.twin_block(moved)) != source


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
