"""Firmware in the loop: the compiled sketch in simavr against the Python twin.

The same command script (full telemetry, ARM with the stick down, climb to 0.5 m with
heartbeats at 25 Hz, hover, stick down until the landing cut) flies through
``simulator.vehicle.SimulatedVehicle("v2")`` and through ``simulator.avr.AvrVehicle`` (the
ATmega1280 build executing in simavr, sensors fed to its emulated ADC and I2C compass, its
ESC pulses measured on the timer pins).

The sensors are noise-free here: with noise the two runs draw different noise (the twin one
sample per tick, the emulator one per millisecond), so their flights diverge like two real
flights and could only be compared statistically. Noise-free, what remains between them is
what differs between the real board and the twin's idealisation:

- the ESCs see a new width ESC_TICK_LEAD_US = 6 ms after the sample (the twin: at once);
- the compass answer the sketch fuses is one tick (20 ms) older (the split HMC6352 read);
- the sketch's ticks run on its own timer, about 7 ms ahead of the twin's (its boot takes
  0.49 s of emulated time, the twin's 0.50 s), and its sensors are sampled on a 1 ms grid;
- avr-libc's sin/cos/exp are not the host's (a few ulp).

These are delays of a fraction of a tick in a loop whose closed-loop time constants are
0.3-1 s, so the flights agree to about a centimetre and a degree (measured: 1.0 cm in
height, 0.7 deg in attitude, 0.19 m in the horizontal drift that the nominal model's EKF
cannot see). The tolerances below are twice those.
"""

from __future__ import annotations

import dataclasses
import math
import queue
import socket
import time

import numpy as np
import pytest

from quadgs.protocol.downlink import FieldsHeader, FullTelemetry, LineSplitter, TelemetryParser
from quadgs.protocol.uplink import Var, encode
from quadgs.simulator.params import NOMINAL, VehicleParams
from tests.avr_support import NEEDS_AVR_EMULATOR

pytestmark = NEEDS_AVR_EMULATOR

TICK_S = NOMINAL.firmware.period_s
FLIGHT_TICKS = 375  # 7.5 s
ARM_S = 0.80
CLIMB_S = 1.00
DESCEND_S = 5.00
HOVER_WINDOW_S = (3.0, 5.0)
STICK_DOWN = 254
CENTRE = 127

HEIGHT_TOL_M = 0.02
ATTITUDE_TOL_RAD = 0.025
# The horizontal position is the tilt integrated twice: the attitude tolerance alone would
# allow metres over the 7.5 s flight. Measured 0.56 m since the v2 ground idle (0.012 rad of
# pitch apart at most); the bound catches a board that flies off somewhere else.
HORIZONTAL_TOL_M = 0.8
PWM_MEAN_TOL_US = 2.0
LANDING_TIME_TOL_S = 0.1
RISE_JITTER_S = 2e-6
#: The watchdog's control register (ATmega1280/2560 data space) and its value for a 120 ms
#: reset timeout: WDE | WDP1 | WDP0.
WDTCSR = 0x60
WDT_RESET_120MS = 0x0B
STACK_BUDGET_BYTES = 1024


def quiet_params() -> VehicleParams:
    """The nominal vehicle with every sensor noise figure at zero."""
    s = NOMINAL.sensors
    return dataclasses.replace(
        NOMINAL,
        sensors=dataclasses.replace(
            s,
            gyro_psd_on_deg2ps2_per_hz=(0.0, 0.0, 0.0),
            gyro_psd_off_deg2ps2_per_hz=(0.0, 0.0, 0.0),
            accel_psd_on_m2ps4_per_hz=(0.0, 0.0, 0.0),
            accel_rms_off_mps2=(0.0, 0.0, 0.0),
            compass_psd_deg2_per_hz=0.0,
            range_noise_rms_count=0.0,
        ),
    )


def script(tick: int) -> bytes:
    """Uplink bytes sent just before step ``tick`` (the station's v2 policy, simplified)."""
    t = tick * TICK_S
    out = b""
    if tick == 1:
        out += encode(Var.PROFILE, 1)
    if tick == round(ARM_S / TICK_S):
        out += encode(Var.HEIGHT, STICK_DOWN) + encode(Var.MOTORS, 1)
    if t >= CLIMB_S and tick % 2 == 0:
        height = CENTRE if t < DESCEND_S else STICK_DOWN
        out += encode(Var.ROLL, CENTRE) + encode(Var.PITCH, CENTRE) + encode(Var.HEIGHT, height)
        out += encode(Var.HEARTBEAT, (tick // 2) % 250)
    return out


@dataclasses.dataclass
class Flight:
    truth: dict[str, np.ndarray]
    telemetry: list[dict[str, float]]
    headers: int
    parser: TelemetryParser
    # What the emulated board reports about itself (None for the twin).
    compass: dict[str, int] | None = None
    pulses: tuple[list[tuple[float, float]], ...] = ()
    late_writes: int | None = None
    ticks: int | None = None
    missed: int | None = None
    wdtcsr: int | None = None
    stack: int | None = None


def fly(vehicle) -> Flight:
    splitter, parser = LineSplitter(), TelemetryParser()
    truth: list[dict[str, float]] = []
    telemetry: list[dict[str, float]] = []
    headers = 0
    flight = Flight({}, telemetry, 0, parser)
    for tick in range(FLIGHT_TICKS):
        vehicle.receive(script(tick))
        down, record = vehicle.step()
        truth.append(record)
        for line in splitter.feed(down):
            parsed = parser.parse(line)
            if isinstance(parsed, FullTelemetry):
                telemetry.append(parsed.values)
            elif isinstance(parsed, FieldsHeader):
                headers += 1
    flight.truth = {key: np.array([r[key] for r in truth]) for key in truth[0]}
    flight.headers = headers
    return flight


@pytest.fixture(scope="module")
def flights() -> tuple[Flight, Flight]:
    from quadgs.simulator.avr import AvrVehicle
    from quadgs.simulator.vehicle import SimulatedVehicle

    params = quiet_params()
    with AvrVehicle(params=params, seed=3, record_pulses=True) as avr:
        emulated = fly(avr)
        emulated.compass = avr.board.compass_counts()
        emulated.pulses = avr.pulses
        emulated.late_writes = avr.board.read_uint("_ZL13g_late_writes")
        emulated.ticks = avr.board.read_uint("_ZL7g_ticks")
        emulated.missed = avr.board.read_uint("_ZL14g_missed_ticks")
        emulated.wdtcsr = avr.board.peek(WDTCSR, 1)[0]
        emulated.stack = avr.board.stack_depth()
    twin = fly(SimulatedVehicle("v2", params=params, seed=3))
    return emulated, twin


def _window(flight: Flight, key: str) -> np.ndarray:
    t = flight.truth["t"]
    lo, hi = HOVER_WINDOW_S
    return flight.truth[key][(t >= lo) & (t < hi)]


def test_both_speak_clean_full_telemetry(flights: tuple[Flight, Flight]) -> None:
    for flight in flights:
        assert sum(flight.parser.rejected.values()) == 0, flight.parser.rejected
        assert flight.headers >= 2  # on selection and again 5 s later
        # One data line per tick from the first tick after the profile packet.
        assert len(flight.telemetry) >= FLIGHT_TICKS - round(0.6 / TICK_S)
    emulated = flights[0]
    t_ms = np.array([v["t_ms"] for v in emulated.telemetry])
    # The sketch's timer tick: 20 ms apart, by millis() (which steps in 1.024 ms units).
    assert np.all(np.abs(np.diff(t_ms) - 20.0) <= 1.0)


def test_the_emulated_flight_follows_the_twin(flights: tuple[Flight, Flight]) -> None:
    emulated, twin = flights
    a, b = emulated.truth, twin.truth
    assert np.max(np.abs(a["h"] - b["h"])) < HEIGHT_TOL_M
    for angle in ("phi", "theta", "psi"):
        assert np.max(np.abs(a[angle] - b[angle])) < ATTITUDE_TOL_RAD, angle
    assert np.max(np.hypot(a["x"] - b["x"], a["y"] - b["y"])) < HORIZONTAL_TOL_M
    # Both climbed to the commanded height and hovered (h_ref = 0.5 m; the LQR has no
    # integral action, so both settle a little below it, at the same place).
    for flight in flights:
        assert 0.40 < np.mean(_window(flight, "h")) < 0.55
    assert abs(np.mean(_window(emulated, "h")) - np.mean(_window(twin, "h"))) < 0.005


def test_same_commands_reach_the_motors(flights: tuple[Flight, Flight]) -> None:
    emulated, twin = flights

    def hover_pwm(flight: Flight, motor: int) -> float:
        lo, hi = (s * 1000.0 for s in HOVER_WINDOW_S)
        return float(np.mean([v[f"pwm{motor}"] for v in flight.telemetry if lo <= v["t_ms"] < hi]))

    for motor in range(1, 5):
        assert abs(hover_pwm(emulated, motor) - hover_pwm(twin, motor)) < PWM_MEAN_TOL_US


def test_esc_pins_carry_exactly_the_written_widths(flights: tuple[Flight, Flight]) -> None:
    emulated, _ = flights
    pulses = emulated.pulses
    rises = [np.array([p[0] for p in esc]) for esc in pulses]
    # One frame every 20.000 ms, all four outputs rising together (timers 3 and 4 started
    # on the same clock edge). simavr moves a pin at the end of the instruction running when
    # its timer fires (a few cycles) and the harness reports rises in whole microseconds:
    # hence 2 us.
    assert len({len(r) for r in rises}) == 1 and len(rises[0]) > 150
    for r in rises:
        assert np.all(np.abs(np.diff(r) - TICK_S) <= RISE_JITTER_S)
        assert np.all(np.abs(r - rises[0]) <= RISE_JITTER_S)
    # Frame by frame, the measured widths are the values the ticks wrote, to 0.5 us.
    frames = [tuple(esc[i][1] for esc in pulses) for i in range(len(rises[0]))]
    written = [
        tuple(v[f"pwm{i}"] for i in range(1, 5)) for v in emulated.telemetry if v["pwm1"] > 0
    ]
    assert frames == written


def test_both_arm_and_land_on_the_cut(flights: tuple[Flight, Flight]) -> None:
    def armed_span(flight: Flight) -> tuple[float, float]:
        armed = [v["t_ms"] / 1000.0 for v in flight.telemetry if v["armed"] == 1.0]
        return armed[0], armed[-1]

    (arm_a, cut_a), (arm_b, cut_b) = armed_span(flights[0]), armed_span(flights[1])
    assert ARM_S <= arm_a < ARM_S + 2 * TICK_S
    assert ARM_S <= arm_b < ARM_S + 2 * TICK_S
    assert DESCEND_S < cut_b < FLIGHT_TICKS * TICK_S
    assert abs(cut_a - cut_b) < LANDING_TIME_TOL_S
    for flight in flights:
        omegas = [flight.truth[f"omega{i}"][-1] for i in range(1, 5)]
        assert max(omegas) < 1.0  # stopped on the floor
        assert flight.telemetry[-1]["pwm1"] == 0.0


def test_timing_watchdog_and_stack_on_the_board(
    flights: tuple[Flight, Flight],
) -> None:
    emulated, _ = flights
    # The tick timer ran the whole flight (it starts about 1 ms after reset) ...
    assert abs(emulated.ticks - FLIGHT_TICKS) <= 1
    # ... no tick came while the previous one still ran, and none wrote its widths after its
    # frame had started (ESC_TICK_LEAD_US held).
    assert emulated.missed == 0
    assert emulated.late_writes == 0
    assert emulated.wdtcsr == WDT_RESET_120MS
    # The stack stays far from the static data (measured: about 300 of 5.9 KiB free).
    assert 100 < emulated.stack < STACK_BUDGET_BYTES


def test_compass_read_is_split_across_ticks(flights: tuple[Flight, Flight]) -> None:
    emulated, _ = flights
    counts = emulated.compass
    ticks = len(emulated.telemetry)
    # One 'A' and one read per tick, and the read never comes before the 6 ms conversion.
    assert counts["requests"] >= ticks
    assert counts["reads"] >= ticks - 1
    assert counts["refused"] == 0
    # The heading it reports is the compass word of one tick earlier, in whole degrees.
    t, psi = emulated.truth["t"], emulated.truth["psi"]
    for v in emulated.telemetry[50::50]:
        true_heading = math.degrees(-np.interp(v["t_ms"] / 1000.0 - TICK_S, t, psi)) % 360.0
        assert abs((v["heading"] - true_heading + 180.0) % 360.0 - 180.0) <= 1.5


def test_kill_stops_the_pulses_within_a_frame() -> None:
    from quadgs.simulator.avr import AvrVehicle

    with AvrVehicle(params=quiet_params(), seed=1) as avr:
        for _ in range(round(0.7 / TICK_S)):
            avr.step()
        assert avr.board.esc_pulse_counts() == (0, 0, 0, 0)  # boots disarmed: no pulses at all
        avr.receive(encode(Var.HEIGHT, STICK_DOWN) + encode(Var.MOTORS, 1))
        for _ in range(5):
            avr.step()
        idle = avr.board.esc_widths_us()
        assert all(1000.0 <= w <= 1400.0 for w in idle), idle
        avr.receive(encode(Var.MOTORS, 0))
        avr.step()
        avr.step()
        stopped_at = avr.board.esc_pulse_counts()
        assert avr.board.esc_widths_us() == (0.0, 0.0, 0.0, 0.0)
        for _ in range(5):
            avr.step()
        assert avr.board.esc_pulse_counts() == stopped_at  # the pins stay low: no pulse at all


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_vehicle_service_serves_the_emulated_sketch_on_zenoh() -> None:
    """``quadgs vehicle --firmware avr``: the sketch's own lines arrive over zenoh."""
    import zenoh

    from quadgs.protocol.links.zenoh_keys import downlink_key, uplink_key, zenoh_config
    from quadgs.simulator.avr import AvrVehicle
    from quadgs.simulator.service import VehicleService

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    lines: queue.Queue[bytes] = queue.Queue()
    splitter = LineSplitter()
    with VehicleService(listen=endpoint, firmware="avr", speed=2.0) as service:
        session = zenoh.open(zenoh_config(connect=endpoint, role="station"))
        try:
            subscriber = session.declare_subscriber(
                downlink_key("sim"),
                lambda sample: [lines.put(x) for x in splitter.feed(sample.payload.to_bytes())],
            )
            publisher = session.declare_publisher(uplink_key("sim"))
            parser = TelemetryParser()
            full = []
            deadline = time.monotonic() + 20.0
            while len(full) < 5 and time.monotonic() < deadline:
                publisher.put(encode(Var.PROFILE, 1))
                try:
                    parsed = parser.parse(lines.get(timeout=0.5))
                except queue.Empty:
                    continue
                if isinstance(parsed, FullTelemetry):
                    full.append(parsed.values)
            subscriber.undeclare()
            publisher.undeclare()
        finally:
            session.close()
        assert isinstance(service.vehicle, AvrVehicle)
    assert len(full) >= 5, parser.rejected
    assert sum(parser.rejected.values()) == 0
    # Disarmed on the floor: motors at 0 us, the range finder's rest reading.
    assert all(v["armed"] == 0.0 and v["pwm1"] == 0.0 for v in full)
    assert all(abs(v["z"] - 0.066) < 0.02 for v in full)


def _full_lines(vehicle, ticks: int, splitter: LineSplitter, parser: TelemetryParser, uplink=None):
    out = []
    for tick in range(ticks):
        if uplink is not None:
            vehicle.receive(uplink(tick))
        down, _ = vehicle.step()
        out += [
            p.values for p in map(parser.parse, splitter.feed(down)) if isinstance(p, FullTelemetry)
        ]
    return out


def test_heartbeat_failsafe_lands_and_latches_on_the_board() -> None:
    from quadgs.simulator.avr import AvrVehicle

    splitter, parser = LineSplitter(), TelemetryParser()
    silent_from = round(2.5 / TICK_S)

    def pilot(tick: int) -> bytes:
        return script(tick) if tick < silent_from else b""

    with AvrVehicle(params=quiet_params(), seed=2) as avr:
        flight = _full_lines(avr, round(7.0 / TICK_S), splitter, parser, pilot)
        t = np.array([v["t_ms"] for v in flight]) / 1000.0
        z_ref = np.array([v["z_ref"] for v in flight])
        # 1 s of silence, then h_ref ramps down at 0.2 m/s (0.004 m per tick) ...
        ramp = (t > 2.5 + 1.1) & (z_ref > 0.05) & (z_ref < 0.45)
        assert ramp.sum() > 20
        assert np.allclose(np.diff(z_ref[ramp]), -0.004, atol=1e-3)
        assert np.all(z_ref[(t > 2.5) & (t < 3.45)] == 0.5)
        # ... and the landing cut stops the motors.
        assert flight[-1]["armed"] == 0.0 and flight[-1]["pwm1"] == 0.0
        assert avr.truth()["omega1"] < 50.0
        # Latched: ARM alone is refused, KILL then ARM is accepted.
        stick_down = encode(Var.HEIGHT, STICK_DOWN)
        avr.receive(stick_down + encode(Var.MOTORS, 1))
        assert _full_lines(avr, 5, splitter, parser)[-1]["armed"] == 0.0
        avr.receive(stick_down + encode(Var.MOTORS, 0) + encode(Var.MOTORS, 1))
        assert _full_lines(avr, 5, splitter, parser)[-1]["armed"] == 1.0
    assert sum(parser.rejected.values()) == 0


def test_the_loop_keeps_time_without_a_compass() -> None:
    from quadgs.simulator.avr import AvrVehicle

    splitter, parser = LineSplitter(), TelemetryParser()
    with AvrVehicle(params=quiet_params(), seed=2) as avr:
        avr.compass_connected = False
        lines = _full_lines(avr, round(1.5 / TICK_S), splitter, parser, script)
        counts = avr.board.compass_counts()
    assert counts["reads"] == 0 and counts["requests"] == 0
    assert len(lines) > 40
    t_ms = np.array([v["t_ms"] for v in lines])
    assert np.all(np.abs(np.diff(t_ms) - 20.0) <= 1.0)  # the bus timeout never stalls a tick
    assert {v["heading"] for v in lines} == {0.0}
