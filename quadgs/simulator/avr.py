"""Firmware in the loop: the compiled v2 sketch in simavr, flying the simulator's plant.

:class:`AvrVehicle` has the interface of :class:`simulator.vehicle.SimulatedVehicle`
(``receive(data)``, ``step() -> (downlink bytes, truth)``), but its flight program is the
real ``firmware/build/<mcu>/quadgs_v2.elf`` executing instruction by instruction in simavr,
through the harness ``firmware/harness/fil.c`` (loaded here with ctypes). Each millisecond of
simulated time, in lockstep:

1. the plant's state is sampled by :func:`simulator.sensors.sample` (H2's kernels, with the
   model vector of :func:`simulator.effects.build_model`) and the counts are set on the
   emulated ADC pins (thesis A.2: 10, 11, 12, 15, 14, 13, 8) and the HMC6352 word on the
   emulated I2C compass;
2. the MCU runs 1 ms (16000 cycles); uplink bytes reach UART0 at the line rate;
3. the ESC pulse widths the harness measured between the edges of the timer pins
   (6, 7, 8, 5) drive :func:`simulator.plant.rotor_target`, and the plant takes one RK4 step
   of :data:`simulator.plant.PHYSICS_DT_S`.

The vehicle powers on at ``t = 0``: the sketch's boot (offset calibration, about 0.5 s)
runs on the emulated board like on the real one.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import threading
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from quadgs.errors import QuadgsError
from quadgs.protocol.firmwares import TABLE, FirmwareName
from quadgs.simulator import firmware as fw
from quadgs.simulator import plant, sensors
from quadgs.simulator.effects import Effect, build_model, calibration_model, effect_tuple
from quadgs.simulator.params import MOTOR_COUNT, NOMINAL, VehicleParams

#: The firmware tree (firmware/Makefile builds the sketch and the harness there).
FIRMWARE_DIR = Path(__file__).resolve().parents[2] / "firmware"
MCUS = ("atmega1280", "atmega2560")
#: The analogRead channel of each entry of ``simulator.sensors``' adc vector
#: (ax, ay, az, gx, gy, gz, range): the pins of thesis A.2 / A.4.
ADC_CHANNELS = (10, 11, 12, 15, 14, 13, 8)
#: Plant step and emulator slice [s]: the plant's own integration step.
STEP_S = plant.PHYSICS_DT_S
#: Control period [s] of one :meth:`AvrVehicle.step`.
TICK_S = NOMINAL.firmware.period_s
_STEP_US = round(STEP_S * 1e6)
_STEPS_PER_TICK = round(TICK_S / STEP_S)
_FIL_OK = 0
_DOWNLINK_CHUNK = 4096
_NOISE_BLOCK = 1000
_PULSE_CHUNK = 256
#: make serialises builds of the same tree between vehicles of one process.
_BUILD_LOCK = threading.Lock()


class AvrError(QuadgsError, RuntimeError):
    """The emulated firmware cannot be built, loaded or run; the message says why."""


def _make(*args: str) -> None:
    if shutil.which("avr-gcc") is None:
        raise AvrError("avr-gcc not found: install gcc-avr, avr-libc and arduino-core-avr")
    with _BUILD_LOCK:
        done = subprocess.run(
            ["make", "-s", "-C", str(FIRMWARE_DIR), *args],
            capture_output=True,
            text=True,
            check=False,
        )
    if done.returncode != 0:
        lines = [line for line in (done.stderr or done.stdout).splitlines() if line.strip()]
        reason = lines[-1] if lines else f"exit status {done.returncode}"
        raise AvrError(f"make -C {FIRMWARE_DIR} {' '.join(args)} failed: {reason}")


def build_firmware(mcu: str = "atmega1280") -> Path:
    """Build (if out of date) the sketch for ``mcu`` and return its ELF file.

    Parameters
    ----------
    mcu : str
        ``"atmega1280"`` or ``"atmega2560"``.

    Returns
    -------
    pathlib.Path
        ``firmware/build/<mcu>/quadgs_v2.elf``.
    """
    if mcu not in MCUS:
        raise AvrError(f"unknown MCU {mcu!r}: choose one of {', '.join(MCUS)}")
    _make(f"MCU={mcu}", f"build/{mcu}/quadgs_v2.elf")
    return FIRMWARE_DIR / "build" / mcu / "quadgs_v2.elf"


def build_harness() -> Path:
    """Build (if out of date) the simavr harness and return the shared library."""
    if not Path("/usr/include/simavr/sim_avr.h").exists():
        raise AvrError("simavr headers not found: install simavr and libsimavr-dev")
    _make("harness")
    return FIRMWARE_DIR / "build" / "host" / "libquadgs_fil.so"


_ELF_MAGIC = b"\x7fELF"
_DATA_OFFSET = 0x800000
#: Last SRAM address of the ATmega1280 and ATmega2560 (8 KiB from 0x200).
_RAMEND = 0x21FF
_EM_AVR = 83


def _check_avr_elf(path: Path) -> None:
    # simavr 1.6 "loads" any file without complaint and then runs empty flash.
    try:
        with path.open("rb") as f:
            head = f.read(20)
    except OSError as exc:
        raise AvrError(f"{path}: cannot read the firmware ({exc.strerror})") from None
    if len(head) < 20 or head[:4] != _ELF_MAGIC or int.from_bytes(head[18:20], "little") != _EM_AVR:
        raise AvrError(f"{path}: not an AVR ELF file (build it with make -C firmware)")


def _load_harness(path: Path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(path))
    vp, i32p, i64p = ctypes.c_void_p, ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_int64)
    u8p, u32p = ctypes.POINTER(ctypes.c_uint8), ctypes.POINTER(ctypes.c_uint32)
    signatures = {
        "fil_new": (vp, [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_int]),
        "fil_free": (None, [vp]),
        "fil_set_adcs": (None, [vp, i32p, i64p, ctypes.c_int]),
        "fil_set_compass": (None, [vp, ctypes.c_int]),
        "fil_uart_send": (ctypes.c_int, [vp, u8p, ctypes.c_int]),
        "fil_uart_read": (ctypes.c_int, [vp, u8p, ctypes.c_int]),
        "fil_run_us": (ctypes.c_int, [vp, ctypes.c_uint32]),
        "fil_time_us": (ctypes.c_uint64, [vp]),
        "fil_esc_halfus": (None, [vp, i32p]),
        "fil_esc_pulses": (None, [vp, u32p]),
        "fil_esc_take_pulses": (
            ctypes.c_int,
            [vp, ctypes.c_int, ctypes.POINTER(ctypes.c_uint64), i32p, ctypes.c_int],
        ),
        "fil_compass_counts": (None, [vp, u32p]),
        "fil_cycle_counts": (None, [vp, ctypes.POINTER(ctypes.c_uint64)]),
        "fil_peek": (ctypes.c_int, [vp, ctypes.c_uint32, u8p, ctypes.c_int]),
    }
    for name, (restype, argtypes) in signatures.items():
        fn = getattr(lib, name)
        fn.restype = restype
        fn.argtypes = argtypes
    return lib


def _ptr(array: np.ndarray, ctype: type) -> ctypes._Pointer:  # type: ignore[name-defined]
    return array.ctypes.data_as(ctypes.POINTER(ctype))


class AvrBoard:
    """The emulated Arduino Mega running a sketch, with the peripherals the harness plays.

    No plant: the caller sets the sensor inputs, sends uplink bytes and advances time. Not
    thread-safe (:class:`AvrVehicle` serialises its callers).

    Parameters
    ----------
    mcu : str
        ``"atmega1280"`` (the thesis's Mega) or ``"atmega2560"``.
    elf : path, optional
        A prebuilt firmware; by default the sketch is built (if out of date) by
        ``make -C firmware``.
    """

    def __init__(self, mcu: str = "atmega1280", elf: str | os.PathLike[str] | None = None):
        self._fil: ctypes.c_void_p | None = None
        self.mcu = mcu
        self.elf = Path(elf) if elf is not None else build_firmware(mcu)
        _check_avr_elf(self.elf)
        self._lib = _load_harness(build_harness())
        err = ctypes.create_string_buffer(256)
        handle = self._lib.fil_new(str(self.elf).encode(), mcu.encode(), err, len(err))
        if not handle:
            raise AvrError(f"simavr: {err.value.decode(errors='replace')}")
        self._fil = ctypes.c_void_p(handle)
        self._symbols: dict[str, tuple[int, int]] | None = None
        #: Uplink bytes refused because the queue to UART0 was full.
        self.uplink_dropped = 0
        self._adc = np.zeros(sensors.ADC_SIZE, dtype=np.int64)
        self._channels = np.array(ADC_CHANNELS, dtype=np.int32)
        self._halfus = np.zeros(MOTOR_COUNT, dtype=np.int32)
        self._down = np.zeros(_DOWNLINK_CHUNK, dtype=np.uint8)
        self._rise = np.zeros(_PULSE_CHUNK, dtype=np.uint64)
        self._width = np.zeros(_PULSE_CHUNK, dtype=np.int32)
        # The arrays never move: their ctypes pointers are made once, not every millisecond.
        self._channels_p = _ptr(self._channels, ctypes.c_int32)
        self._adc_p = _ptr(self._adc, ctypes.c_int64)
        self._halfus_p = _ptr(self._halfus, ctypes.c_int32)

    def _open(self) -> ctypes.c_void_p:
        if self._fil is None:
            raise AvrError("the emulated board is closed")
        return self._fil

    # -- inputs and time ----------------------------------------------------------------------
    def set_inputs(self, adc: np.ndarray, compass_tenths: int | None) -> None:
        """The sensors from now on.

        Parameters
        ----------
        adc : array of int
            ``[ax, ay, az, gx, gy, gz, range]`` counts (0..1023), as
            :func:`simulator.sensors.sample` gives them; set on the pins of
            :data:`ADC_CHANNELS`.
        compass_tenths : int or None
            The heading word the HMC6352 latches at its next 'A' [tenths of degree];
            ``None``: no compass on the bus.
        """
        fil = self._open()
        self._adc[:] = adc
        self._lib.fil_set_adcs(fil, self._channels_p, self._adc_p, sensors.ADC_SIZE)
        self._lib.fil_set_compass(fil, -1 if compass_tenths is None else int(compass_tenths))

    def send(self, data: bytes) -> int:
        """Queue uplink bytes for UART0 (they arrive at the line rate); returns how many.

        More than the harness queue holds (4 KiB, 0.35 s of line time) is lost, as on a link
        that sends faster than UART0 takes, and counted in :attr:`uplink_dropped`.
        """
        fil = self._open()
        buf = np.frombuffer(bytes(data), dtype=np.uint8).copy()
        n = self._lib.fil_uart_send(fil, _ptr(buf, ctypes.c_uint8), buf.size)
        self.uplink_dropped += buf.size - n
        return n

    def run_us(self, us: int) -> None:
        """Run the MCU for ``us`` microseconds of simulated time."""
        status = self._lib.fil_run_us(self._open(), us)
        if status != _FIL_OK:
            raise AvrError(
                f"the emulated {self.mcu} stopped at t = {self.time_s:.3f} s "
                f"({'crashed' if status == -1 else 'halted'})"
            )

    @property
    def time_s(self) -> float:
        """The MCU's clock since reset [s]."""
        return float(self._lib.fil_time_us(self._open())) * 1e-6

    def read_downlink(self) -> bytes:
        """What the sketch transmitted on UART0 since the last call."""
        fil, down, chunks = self._open(), self._down, []
        while True:
            n = self._lib.fil_uart_read(fil, _ptr(down, ctypes.c_uint8), down.size)
            if n == 0:
                return b"".join(chunks)
            chunks.append(down[:n].tobytes())

    # -- the ESC pins ---------------------------------------------------------------------------
    def esc_halfus(self) -> np.ndarray:
        """Last complete pulse on each ESC pin, in 0.5 us steps (0: no pulse for 25 ms).

        The array is reused by the next call.
        """
        self._lib.fil_esc_halfus(self._open(), self._halfus_p)
        return self._halfus

    def esc_widths_us(self) -> tuple[float, ...]:
        """The pulse widths last measured on the four ESC pins [us] (0 = no pulses)."""
        return tuple(float(h) / 2.0 for h in self.esc_halfus())

    def esc_pulse_counts(self) -> tuple[int, ...]:
        """Rising edges seen on each ESC pin since power-on."""
        out = np.zeros(MOTOR_COUNT, dtype=np.uint32)
        self._lib.fil_esc_pulses(self._open(), _ptr(out, ctypes.c_uint32))
        return tuple(int(v) for v in out)

    def take_pulses(self) -> tuple[list[tuple[float, float]], ...]:
        """Per ESC, the pulses completed since the last call: (rise time [s], width [us])."""
        fil, rise, width = self._open(), self._rise, self._width
        out: tuple[list[tuple[float, float]], ...] = tuple([] for _ in range(MOTOR_COUNT))
        for esc in range(MOTOR_COUNT):
            n = self._lib.fil_esc_take_pulses(
                fil, esc, _ptr(rise, ctypes.c_uint64), _ptr(width, ctypes.c_int32), rise.size
            )
            out[esc].extend((float(rise[i]) * 1e-6, float(width[i]) / 2.0) for i in range(n))
        return out

    # -- inspection -----------------------------------------------------------------------------
    def compass_counts(self) -> dict[str, int]:
        """HMC6352 bus traffic: 'A' commands, reads answered, reads refused (busy)."""
        out = np.zeros(3, dtype=np.uint32)
        self._lib.fil_compass_counts(self._open(), _ptr(out, ctypes.c_uint32))
        return {"requests": int(out[0]), "reads": int(out[1]), "refused": int(out[2])}

    def peek(self, address: int, size: int) -> bytes:
        """``size`` bytes of the MCU's data space (registers, I/O, SRAM) at ``address``."""
        out = np.zeros(size, dtype=np.uint8)
        n = self._lib.fil_peek(self._open(), address, _ptr(out, ctypes.c_uint8), size)
        return out[:n].tobytes()

    def symbol(self, name: str) -> tuple[int, int]:
        """Data-space address and size [bytes] of the sketch's variable ``name``.

        ``name`` is the ELF symbol as ``avr-nm`` lists it (C++ statics are mangled, e.g.
        ``_ZL13g_late_writes``).
        """
        if self._symbols is None:
            listing = subprocess.run(
                ["avr-nm", "-S", str(self.elf)], capture_output=True, text=True, check=False
            )
            if listing.returncode != 0:
                raise AvrError(f"avr-nm cannot list {self.elf}: {listing.stderr.strip()}")
            self._symbols = {}
            for line in listing.stdout.splitlines():
                parts = line.split()
                # "address size type name", or "address type name" for unsized markers
                # such as _end; AVR data addresses carry the 0x800000 data-space offset.
                if len(parts) == 4 and parts[2] in "bBdD":
                    address, size = int(parts[0], 16), int(parts[1], 16)
                elif len(parts) == 3 and parts[1] in "bBdDN":
                    address, size = int(parts[0], 16), 0
                else:
                    continue
                if address >= _DATA_OFFSET:
                    self._symbols[parts[-1]] = (address - _DATA_OFFSET, size)
        if name not in self._symbols:
            raise AvrError(f"{self.elf}: no variable {name!r}")
        return self._symbols[name]

    def read_uint(self, name: str) -> int:
        """The sketch's unsigned little-endian variable ``name`` now."""
        address, size = self.symbol(name)
        return int.from_bytes(self.peek(address, size), "little")

    def stack_depth(self) -> int:
        """Deepest the stack has reached since power-on [bytes], from RAMEND down.

        simavr starts the SRAM zeroed and nothing but the stack writes between the end of
        the static data (``_end``) and RAMEND (the sketch allocates nothing), so the lowest
        non-zero byte there marks the deepest push (a zero pushed last is missed).
        """
        low = self.symbol("_end")[0]
        free = self.peek(low, _RAMEND + 1 - low)
        untouched = len(free) - len(free.lstrip(b"\x00"))
        return len(free) - untouched

    def cpu_cycles(self) -> tuple[int, int]:
        """CPU cycles since power-on: all of them, and those the sketch spent asleep."""
        out = np.zeros(2, dtype=np.uint64)
        self._lib.fil_cycle_counts(self._open(), _ptr(out, ctypes.c_uint64))
        return int(out[0]), int(out[1])

    def cpu_load(self) -> float:
        """Fraction of the cycles since power-on the sketch was awake (boot included)."""
        total, asleep = self.cpu_cycles()
        return (total - asleep) / total if total else 0.0

    def close(self) -> None:
        """Release the emulator (idempotent)."""
        if self._fil is not None:
            self._lib.fil_free(self._fil)
            self._fil = None

    def __enter__(self) -> AvrBoard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        if getattr(self, "_fil", None) is not None:
            self.close()


class AvrVehicle:
    """The simulated vehicle flown by the compiled sketch in simavr.

    Parameters
    ----------
    firmware : str
        ``"avr"`` (or ``"v2"``: the sketch is the v2 firmware); the same first parameter as
        :class:`simulator.vehicle.SimulatedVehicle`.
    effects : iterable of Effect
        Left-out effects injected into the plant (MODEL.md), as for the Python twin.
    seed : int
        Seed of the sensor noise.
    params : VehicleParams
        The vehicle.
    mcu : str
        The emulated board's MCU: ``"atmega1280"`` (the thesis's Mega) or ``"atmega2560"``.
    elf : path, optional
        A prebuilt firmware; by default the sketch is built (if out of date) by
        ``make -C firmware``.
    record_pulses : bool
        Keep every ESC pulse measured (:attr:`pulses`), for tests and plots.
    """

    def __init__(
        self,
        firmware: FirmwareName = "avr",
        effects: Iterable[Effect] = (),
        seed: int = 0,
        params: VehicleParams = NOMINAL,
        mcu: str = "atmega1280",
        elf: str | os.PathLike[str] | None = None,
        record_pulses: bool = False,
    ) -> None:
        # receive() may come from a link's thread while step() runs on the clock's.
        self._lock = threading.Lock()
        self.board: AvrBoard | None = None
        # the board runs the sketch: any firmware that speaks the sketch's wire protocol
        if firmware not in TABLE or TABLE[firmware].wire != TABLE["avr"].wire:
            raise AvrError(f"the emulated board runs the v2 sketch, not firmware {firmware!r}")
        self.firmware = "avr"
        self.effects = effect_tuple(effects)
        self.seed = int(seed)
        self.params = params
        self.period_s = TICK_S
        self.mcu = mcu
        # Bad effects are refused before anything is built or loaded.
        self._model = build_model(self.effects, params)
        # The sketch's offset calibration reads the sensors as the twin's v2 boot does.
        self._boot_model = calibration_model(self._model)
        self._boot_end_s = fw.boot_timeline(TABLE["avr"].wire, params).first_tick_s
        #: The emulated Mega (pins, memory, counters), for inspection.
        self.board = AvrBoard(mcu, elf)
        self.elf = self.board.elf

        self._x = plant.rest_state(params, self._model)
        self._dx = np.zeros(plant.STATE_SIZE)
        self._work = np.zeros((5, plant.STATE_SIZE))
        self._target = np.zeros(MOTOR_COUNT)
        self._adc = np.zeros(sensors.ADC_SIZE, dtype=np.int64)
        self._rng = np.random.default_rng(seed)
        self._noise = np.zeros((0, sensors.NOISE_SIZE))
        self._noise_at = 0
        # Commands in force by plant step, for the latency effect (the ESC chain's delay).
        latency_steps = max(0, round(self._model[plant.M_LATENCY] / STEP_S))
        self._pwm_delay = np.zeros((latency_steps + 1, MOTOR_COUNT), dtype=np.int64)
        self._step_index = 0
        self._record_pulses = record_pulses
        #: False unplugs the compass: the emulated HMC6352 stops answering on the bus.
        self.compass_connected = True
        #: Per ESC, the pulses measured so far as (rise time [s], width [us]) when
        #: ``record_pulses``.
        self.pulses: tuple[list[tuple[float, float]], ...] = tuple([] for _ in range(MOTOR_COUNT))
        self.t_s = 0.0

    def _board(self) -> AvrBoard:
        if self.board is None:
            raise AvrError("the emulated vehicle is closed")
        return self.board

    # -- the link ---------------------------------------------------------------------------
    def receive(self, data: bytes) -> None:
        """Uplink bytes arriving on UART0 from now on (at the line rate); thread-safe.

        Beyond the 4 KiB the harness queues, bytes are lost and counted
        (:attr:`uplink_dropped`).
        """
        if not data:
            return
        with self._lock:
            self._board().send(data)

    @property
    def uplink_dropped(self) -> int:
        """Uplink bytes refused because the queue to UART0 was full."""
        return self._board().uplink_dropped

    # -- time -------------------------------------------------------------------------------
    def step(self) -> tuple[bytes, dict[str, float]]:
        """Advance one control period (20 ms) of emulated firmware and plant.

        Returns
        -------
        downlink : bytes
            What the sketch sent on UART0 during the period.
        truth : dict
            PROTOCOL.md's truth record at the start of the period: t [s], x, y, h [m],
            u, v, w [m/s], phi, theta, psi [rad], p, q, r [rad/s], omega1..omega4 [rad/s].
        """
        with self._lock:
            board = self._board()
            truth = self.truth()
            self._run_steps(board, _STEPS_PER_TICK)
            if self._record_pulses:
                for mine, new in zip(self.pulses, board.take_pulses(), strict=True):
                    mine.extend(new)
            return board.read_downlink(), truth

    def _next_noise(self) -> np.ndarray:
        if self._noise_at == self._noise.shape[0]:
            self._noise = self._rng.standard_normal((_NOISE_BLOCK, sensors.NOISE_SIZE))
            self._noise_at = 0
        row = self._noise[self._noise_at]
        self._noise_at += 1
        return row

    def _run_steps(self, board: AvrBoard, n: int) -> None:
        for _ in range(n):
            mag = sensors.sample(
                self._x,
                self.t_s,
                self._target,
                self._model if self.t_s >= self._boot_end_s else self._boot_model,
                True,
                self._next_noise(),
                self._adc,
                self._dx,
            )
            board.set_inputs(self._adc, int(mag) if self.compass_connected else None)
            board.run_us(_STEP_US)
            slot = self._step_index % self._pwm_delay.shape[0]
            # Widths come in 0.5 us steps; the ESC model takes whole microseconds.
            self._pwm_delay[slot] = (board.esc_halfus() + 1) // 2
            oldest = (self._step_index + 1) % self._pwm_delay.shape[0]
            plant.rotor_target(self._pwm_delay[oldest], self._model, self._target)
            plant.rk4_step(self._x, self.t_s, STEP_S, self._target, self._model, True, self._work)
            self._step_index += 1
            self.t_s = self._step_index * STEP_S

    # -- observation ------------------------------------------------------------------------
    def truth(self) -> dict[str, float]:
        """The plant's state now, as PROTOCOL.md's truth record (see :meth:`step`)."""
        x = self._x
        phi, theta, psi = plant.euler_angles(x)
        record = {
            "t": self.t_s,
            "x": float(x[plant.X_POS]),
            "y": float(x[plant.X_POS + 1]),
            "h": float(-x[plant.X_POS + 2]),
            "u": float(x[plant.X_VEL]),
            "v": float(x[plant.X_VEL + 1]),
            "w": float(x[plant.X_VEL + 2]),
            "phi": float(phi),
            "theta": float(theta),
            "psi": float(psi),
            "p": float(x[plant.X_RATE]),
            "q": float(x[plant.X_RATE + 1]),
            "r": float(x[plant.X_RATE + 2]),
        }
        for i in range(MOTOR_COUNT):
            record[f"omega{i + 1}"] = float(x[plant.X_ROTOR + i])
        return record

    def info(self) -> dict[str, object]:
        """What the vehicle is, for the ``info`` queryable."""
        return {
            "firmware": TABLE["avr"].wire,
            "runtime": f"compiled sketch in simavr ({self.mcu})",
            "elf": str(self.elf),
            "model": "quadgs nominal (MODEL.md)",
            "effects": [e.spec() for e in self.effects],
            "seed": self.seed,
        }

    @property
    def servo_us(self) -> tuple[int, ...]:
        """The widths last measured on the ESC pins, in whole microseconds (0 = stopped)."""
        return tuple(int(w) for w in self._board().esc_widths_us())

    @property
    def emulated_time_s(self) -> float:
        """The MCU's own clock since reset [s] (equals ``t_s`` in lockstep)."""
        return self._board().time_s

    def close(self) -> None:
        """Release the emulator (idempotent)."""
        with self._lock:
            if self.board is not None:
                self.board.close()
                self.board = None

    def __enter__(self) -> AvrVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = [
    "ADC_CHANNELS",
    "MCUS",
    "AvrBoard",
    "AvrError",
    "AvrVehicle",
    "build_firmware",
    "build_harness",
]
