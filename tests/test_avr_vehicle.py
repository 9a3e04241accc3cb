"""AvrVehicle's contract: clear one-line errors, the SimulatedVehicle interface, the harness's
peripherals seen from the sketch."""

from __future__ import annotations

import pytest

from quadgs.effects import parse_effects
from quadgs.errors import QuadgsError
from quadgs.protocol.downlink import BasicTelemetry, LineSplitter, StatusLine, TelemetryParser
from quadgs.protocol.uplink import Var, encode
from quadgs.simulator.effects import EffectError
from tests.avr_support import NEEDS_AVR_EMULATOR

pytestmark = NEEDS_AVR_EMULATOR


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"mcu": "atmega328p"}, "AvrError", "unknown MCU 'atmega328p'"),
        ({"firmware": "thesis"}, "AvrError", "runs the v2 sketch, not firmware 'thesis'"),
        ({"elf": "/nonexistent/quadgs.elf"}, "AvrError", "cannot read the firmware"),
        ({"elf": __file__}, "AvrError", "not an AVR ELF file"),
        ({"effects": ["no_such_effect"]}, "EffectError", "no_such_effect"),
    ],
)
def test_bad_arguments_raise_one_line_errors(kwargs, error, message) -> None:
    from quadgs.simulator.avr import AvrError, AvrVehicle

    expected = {"AvrError": AvrError, "EffectError": EffectError}[error]
    with pytest.raises(expected) as caught:
        AvrVehicle(**kwargs)
    assert isinstance(caught.value, QuadgsError)
    assert message in str(caught.value)
    assert "\n" not in str(caught.value)


def test_a_closed_vehicle_refuses_to_run() -> None:
    from quadgs.simulator.avr import AvrError, AvrVehicle

    vehicle = AvrVehicle()
    vehicle.step()
    vehicle.close()
    vehicle.close()
    with pytest.raises(AvrError, match="closed"):
        vehicle.step()
    with pytest.raises(AvrError, match="closed"):
        vehicle.receive(b"\xff\x04\x00")


def test_boot_prints_its_status_line_then_basic_telemetry() -> None:
    from quadgs.simulator.avr import AvrVehicle

    splitter, parser = LineSplitter(), TelemetryParser()
    with AvrVehicle(seed=4) as vehicle:
        assert vehicle.firmware == "avr" and vehicle.info()["firmware"] == "v2"
        parsed = []
        for _ in range(20):
            down, truth = vehicle.step()
            parsed += [parser.parse(line) for line in splitter.feed(down)]
        assert truth["t"] == pytest.approx(19 * 0.02)
        # Lockstep: the MCU's own clock is the plant's, to the cycle.
        assert vehicle.emulated_time_s == pytest.approx(20 * 0.02, abs=1e-6)
        # Calibrating (about 0.5 s): the status line only; then basic telemetry every tick.
        assert isinstance(parsed[0], StatusLine)
        assert parsed[0].text.startswith("Calculating offset")
        assert len(parsed) == 1
        for _ in range(20):
            down, _ = vehicle.step()
            parsed += [parser.parse(line) for line in splitter.feed(down)]
        basic = [p for p in parsed[1:] if isinstance(p, BasicTelemetry)]
        assert len(basic) >= 14
        assert all(p.height_m == pytest.approx(0.07) for p in basic)
        assert sum(parser.rejected.values()) == 0


def test_uplink_beyond_the_uart_queue_is_dropped_and_counted() -> None:
    from quadgs.simulator.avr import AvrVehicle

    with AvrVehicle() as vehicle:
        vehicle.receive(encode(Var.HEARTBEAT, 1) * 2000)  # 6000 bytes, 0.5 s of line time
        assert vehicle.uplink_dropped == 6000 - 4096
        vehicle.step()


def _arm_and_collect(vehicle, ms_after_arm: int) -> list[tuple[float, float]]:
    for _ in range(30):
        vehicle.step()
    vehicle.receive(encode(Var.HEIGHT, 254) + encode(Var.MOTORS, 1))
    for _ in range(ms_after_arm // 20):
        vehicle.step()
    return vehicle.pulses[0]


def test_the_mega_2560_build_runs_too() -> None:
    from quadgs.simulator.avr import AvrVehicle

    with AvrVehicle(mcu="atmega2560", record_pulses=True) as vehicle:
        pulses = _arm_and_collect(vehicle, 200)
    assert len(pulses) >= 8
    assert all(1100.0 < width < 1400.0 for _, width in pulses)


def test_latency_effect_delays_the_motors_not_the_pins() -> None:
    """The ``latency`` effect sits between the measured pins and the plant's motors."""
    from quadgs.simulator.avr import AvrVehicle

    def first_pulse_and_spin_s(effects: list[str]) -> tuple[float, float]:
        with AvrVehicle(effects=parse_effects(effects), record_pulses=True) as vehicle:
            for _ in range(30):
                vehicle.step()
            vehicle.receive(encode(Var.HEIGHT, 254) + encode(Var.MOTORS, 1))
            for _ in range(3):  # armed on the floor: the pins carry the idle, no rotor turns
                vehicle.step()
            vehicle.receive(encode(Var.HEIGHT, 127))  # the stick rises: lift-off
            spin = None
            for _ in range(20):
                _, truth = vehicle.step()
                if spin is None and truth["omega1"] > 1.0:
                    spin = truth["t"]
            return vehicle.pulses[0][0][0], spin

    pin_now, spin_now = first_pulse_and_spin_s([])
    pin_late, spin_late = first_pulse_and_spin_s(["latency:s=0.1"])
    assert pin_late == pytest.approx(pin_now, abs=1e-6)  # the sketch itself is unchanged
    assert spin_late - spin_now == pytest.approx(0.1, abs=0.021)  # a step is 20 ms
