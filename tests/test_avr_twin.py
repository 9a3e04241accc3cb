"""The sketch compiled for the AVR computes what the Python twin computes, byte for byte.

Open loop: the emulated board (simulator.avr.AvrBoard, the ATmega1280 build in simavr) and the
twin (simulator.firmware's v2 kernels) get the same scripted readings and uplink packets tick
by tick, and their full-profile telemetry lines are compared as bytes, checksum included. The
readings exercise the EKF (tilt, rates, a heading that wraps through north), the height
filter and the landing cut, ARM, setpoints and heartbeats.

What the board does differently from a bare call of the core is modelled on the twin's side,
not tolerated: the twin is given the board's own millis() of each tick (from its lines) and,
like the sketch's split HMC6352 read, the compass word of the previous tick.

This goes further than the host build of the core (tests/test_firmware_core.py): here the
compiler is avr-gcc, the float library avr-libc's (its own sinf, cosf, expf, lroundf) and
every number passes through the sketch's I/O. A line may still differ in a last printed digit
where avr-libc's sinf/cosf round differently from the host's; none did over this script, and
the test allows at most 1 % of lines to differ, each only in the last digit of an angle.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadgs.protocol.downlink import FULL_FIELDS, format_fields_header, format_full
from quadgs.protocol.uplink import Var, encode
from quadgs.simulator import firmware as fw
from quadgs.simulator.params import NOMINAL
from tests.avr_support import NEEDS_AVR_EMULATOR

pytestmark = NEEDS_AVR_EMULATOR

TICKS = 300
TICK_US = round(NOMINAL.firmware.period_s * 1e6)
REST = np.array([512, 512, 614, 381, 381, 381, 1023], dtype=np.int64)
BOOT_HEADING = 1234
#: Readings and packets are changed this long before the tick they are for: the sketch
#: samples within about 1 ms after its tick and its compass 'A' comes about 1.3 ms after it.
LEAD_US = 10_000
ANGLE_FIELDS = ("phi", "theta", "psi")
MAX_DIFFERING_FRACTION = 0.01
#: Armed with the stick down from tick 5 (the ground idle), setpoints from this tick on.
LIFT_OFF_TICK = 40


def readings(seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Scripted ADC counts (TICKS x 7) and compass words (TICKS) for an open-loop flight."""
    rng = np.random.default_rng(seed)
    k = np.arange(TICKS)
    adc = np.empty((TICKS, 7), dtype=np.int64)
    # Accelerometer: slow tilts of a few degrees plus noise (x, y around 512; z near 1 g).
    adc[:, 0] = 512 + np.round(25 * np.sin(k / 23.0)) + rng.integers(-4, 5, TICKS)
    adc[:, 1] = 512 + np.round(20 * np.cos(k / 31.0)) + rng.integers(-4, 5, TICKS)
    adc[:, 2] = 614 + rng.integers(-6, 7, TICKS)
    # Gyros: rates of a few deg/s around the rest level.
    adc[:, 3:6] = 381 + np.round(8 * np.sin(k[:, None] / np.array([11.0, 13.0, 17.0])))
    adc[:, 3:6] += rng.integers(-3, 4, (TICKS, 3))
    # Range finder: on the floor, up to about 0.5 m (count 170), hover, down again.
    height = np.interp(k, [0, 60, 110, 220, 270, TICKS], [1023, 1023, 170, 170, 1023, 1023])
    adc[:, 6] = np.round(height) + rng.integers(-8, 9, TICKS)
    adc = np.clip(adc, 0, 1023)
    # Compass: a heading that turns through north and back, with noise.
    heading = np.round(3600 + 150 * np.sin(k / 40.0)) + rng.integers(-20, 21, TICKS)
    # Tick 0 is the board's first control tick, which still sees the boot's readings.
    adc[0] = REST
    heading[0] = BOOT_HEADING
    return adc, (heading % 3600).astype(np.int64)


def uplink(tick: int) -> bytes:
    """Packets to handle at ``tick``: full profile (sent during the boot), ARM with the stick
    down, heartbeats on the ground (idle), then flying from ``LIFT_OFF_TICK``."""
    if tick == 0:
        return encode(Var.PROFILE, 1)
    if tick == 5:
        return encode(Var.HEIGHT, 254) + encode(Var.MOTORS, 1)
    if 5 < tick < LIFT_OFF_TICK and tick % 5 == 0:
        return encode(Var.HEARTBEAT, tick)
    if tick >= LIFT_OFF_TICK and tick % 2 == 0:
        roll = 127 + round(40 * np.sin(tick / 25.0))
        return (
            encode(Var.ROLL, roll)
            + encode(Var.PITCH, 127)
            + encode(Var.HEIGHT, 127)
            + encode(Var.HEARTBEAT, (tick // 2) % 250)
        )
    return b""


def _lines(data: bytes) -> list[bytes]:
    return [line + b"\r\n" for line in data.split(b"\r\n")[:-1]]


def fly_board(adc: np.ndarray, mag: np.ndarray) -> list[bytes]:
    """The board's lines from its first control tick on (the boot's status line dropped)."""
    from quadgs.simulator.avr import AvrBoard

    with AvrBoard() as board:
        board.set_inputs(adc[0], int(mag[0]))
        # Find the tick timer's phase to 100 us: it starts counting at reset.
        ticks = board.read_uint("_ZL7g_ticks")
        while board.read_uint("_ZL7g_ticks") == ticks:
            board.run_us(100)
        board.run_us(TICK_US - LEAD_US)  # now LEAD_US before the next tick
        board.send(uplink(0))  # waits in the receive ring until the first control tick
        # Boot: readings at rest until the first control tick (tick 0) has begun to send.
        status = b"Calculating offset. Please wait \r\n"
        down = b""
        while len(down) <= len(status):
            board.run_us(TICK_US)
            down += board.read_downlink()
        assert down.startswith(status)
        down = down[len(status) :]
        for tick in range(1, TICKS):
            board.set_inputs(adc[tick], int(mag[tick]))
            board.send(uplink(tick))
            board.run_us(TICK_US)
            down += board.read_downlink()
        board.run_us(TICK_US)
        down += board.read_downlink()
    return _lines(down)


def fly_twin(adc: np.ndarray, mag: np.ndarray, t_ms: list[int]) -> list[bytes]:
    state = fw.new_firmware_state("v2", NOMINAL)
    n = fw.boot_timeline("v2", NOMINAL).calibration_readings
    fw.firmware_calibrate(state, np.tile(adc[0], (n, 1)), np.full(n, mag[0]))
    servo = np.zeros(4, dtype=np.int64)
    telemetry = np.zeros(len(FULL_FIELDS))
    out = []
    for tick in range(TICKS):
        packets = uplink(tick)
        if packets:
            fw.firmware_receive(state, np.frombuffer(packets, dtype=np.uint8))
        # The sketch fuses the answer to the previous tick's 'A' command (tick 0: the one
        # sent at boot, which saw the boot's heading).
        heading = int(mag[max(tick - 1, 0)])
        flags = fw.firmware_tick(state, t_ms[tick], adc[tick], heading, servo, telemetry)
        if flags & fw.FLAG_HEADER:
            out.append(format_fields_header(FULL_FIELDS))
        if flags & fw.FLAG_FULL:
            out.append(format_full(telemetry))
    return out


@pytest.fixture(scope="module")
def both() -> tuple[list[bytes], list[bytes]]:
    adc, mag = readings()
    board = fly_board(adc, mag)
    data = [line for line in board if not line.startswith(b"#")]
    t_ms = [int(line.split(b",", 1)[0]) for line in data]
    assert len(t_ms) == TICKS
    return board, fly_twin(adc, mag, t_ms)


def test_the_script_exercises_the_flight_program(both) -> None:
    board, _ = both
    rows = [line.split(b"*")[0].split(b",") for line in board if not line.startswith(b"#")]
    armed = [float(r[FULL_FIELDS.index("armed")]) for r in rows]
    pwm1 = [float(r[FULL_FIELDS.index("pwm1")]) for r in rows]
    heading = {float(r[FULL_FIELDS.index("heading")]) for r in rows}
    assert armed[3] == 0.0 and armed[10] == 1.0  # ARM accepted at tick 5
    pwm = [[float(r[FULL_FIELDS.index(f"pwm{i}")]) for i in (1, 2, 3, 4)] for r in rows]
    idle = NOMINAL.firmware.ground_idle_us
    assert all(p == [idle] * 4 for p in pwm[7:LIFT_OFF_TICK])  # on the ground, at idle
    assert armed[-1] == 0.0  # the landing cut after the climb and descent
    assert len(set(pwm1)) > 50
    assert {0.0, 359.0} <= heading  # the heading wraps through north
    assert sum(line.startswith(b"#fields") for line in board) >= 2  # selection, 5 s later


def test_board_and_twin_send_the_same_bytes(both) -> None:
    board, twin = both
    assert len(board) == len(twin)
    differing = [(b, t) for b, t in zip(board, twin, strict=True) if b != t]
    assert len(differing) <= MAX_DIFFERING_FRACTION * len(board)
    for line_board, line_twin in differing:
        fields_b = line_board.split(b"*")[0].split(b",")
        fields_t = line_twin.split(b"*")[0].split(b",")
        for name, vb, vt in zip(FULL_FIELDS, fields_b, fields_t, strict=True):
            if vb != vt:
                assert name in ANGLE_FIELDS, (name, line_board, line_twin)
                assert abs(float(vb) - float(vt)) <= 1.5e-4, (name, line_board, line_twin)
