"""Shared helpers of the firmware tests: the host-compiled C core and reading sequences.

``build_core(dir)`` compiles ``firmware/core/qg_core.c`` with the host gcc
(``-O2 -shared -fPIC -ffp-contract=off``) and loads it with ctypes; :class:`QgState`
mirrors ``qg_state`` field for field, built from the slots qg_state.h is generated from
(checked against ``qg_state_bytes()``).
"""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from pathlib import Path
from typing import NamedTuple

import numpy as np

from quadgs.protocol.downlink import FULL_FIELDS
from quadgs.simulator import firmware as fw
from quadgs.simulator import firmware_layout as layout
from quadgs.simulator.effects import build_model
from quadgs.simulator.params import NOMINAL
from quadgs.simulator.plant import SERVO_HISTORY, STATE_SIZE, X_POS, plant_tick, rest_state
from quadgs.simulator.sensors import ADC_SIZE, NOISE_SIZE, sample, sample_at_rest, standard_noise

CORE_DIR = Path(__file__).resolve().parent.parent / "firmware" / "core"
CFLAGS = ("-std=c99", "-O2", "-shared", "-fPIC", "-ffp-contract=off", "-Wall", "-Wextra")

_f = ctypes.c_float
_i32 = ctypes.c_int32
_u32 = ctypes.c_uint32


_C_TYPES = {"fpar": _f, "ipar": _i32, "fst": _f, "ist": _i32}
_C_TYPE_NAMES = {"uint32_t": _u32}


def _slot_fields(arrays: tuple[layout.SlotArray, ...]) -> list[tuple[str, type]]:
    """The C fields of the slots of ``arrays`` that C keeps, in slot order."""
    fields = []
    for array in arrays:
        for slot in array.slots:
            if slot.c_name is not None:
                ctype = _C_TYPE_NAMES[slot.c_type] if slot.c_type else _C_TYPES[array.field]
                fields.append((slot.c_name, ctype * slot.count if slot.count > 1 else ctype))
    return fields


class QgParams(ctypes.Structure):
    """ctypes mirror of ``qg_params``, built from :mod:`simulator.firmware_layout` (what
    qg_params.h is generated from)."""

    _fields_ = (("gains", (_f * 8) * 4), *_slot_fields((layout.FLOAT_PARAMS, layout.INT_PARAMS)))


class QgState(ctypes.Structure):
    """ctypes mirror of ``qg_state``, built from the same slots as qg_state.h."""

    _fields_ = (
        ("params", QgParams),
        ("kind", _i32),
        *_slot_fields((layout.FLOAT_STATE, layout.INT_STATE)),
        ("rx", ctypes.c_uint8 * fw.RX_SIZE),
    )


def build_core(out_dir: Path) -> ctypes.CDLL:
    """Compile the C core for the host into ``out_dir`` and load it."""
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc not found: the host build of firmware/core needs it")
    lib_path = out_dir / "libqg_core.so"
    subprocess.run(
        [gcc, *CFLAGS, "-o", str(lib_path), str(CORE_DIR / "qg_core.c"), "-lm"],
        check=True,
        capture_output=True,
    )
    lib = ctypes.CDLL(str(lib_path))
    p_state = ctypes.POINTER(QgState)
    p_i16 = ctypes.POINTER(ctypes.c_int16)
    p_f = ctypes.POINTER(ctypes.c_float)
    lib.qg_state_bytes.restype = ctypes.c_ulong
    lib.qg_init.argtypes = (p_state, ctypes.c_int)
    lib.qg_init.restype = ctypes.c_int
    lib.qg_default_params.argtypes = (ctypes.POINTER(QgParams), ctypes.c_int)
    lib.qg_calibrate_add.argtypes = (p_state, p_i16, ctypes.c_int16)
    lib.qg_calibrate_finish.argtypes = (p_state,)
    lib.qg_receive.argtypes = (p_state, ctypes.POINTER(ctypes.c_uint8), ctypes.c_int)
    lib.qg_receive.restype = ctypes.c_int
    lib.qg_tick.argtypes = (p_state, ctypes.c_uint32, p_i16, ctypes.c_int16, p_i16, p_f)
    lib.qg_tick.restype = ctypes.c_int
    lib.qg_format_line.argtypes = (ctypes.c_int, p_f, ctypes.c_char_p, ctypes.c_int)
    lib.qg_format_line.restype = ctypes.c_int
    lib.qg_format_basic.argtypes = (ctypes.c_float, ctypes.c_float, ctypes.c_char_p, ctypes.c_int)
    lib.qg_format_basic.restype = ctypes.c_int
    lib.qg_format_full.argtypes = (p_f, ctypes.c_char_p, ctypes.c_int)
    lib.qg_format_full.restype = ctypes.c_int
    lib.qg_format_fields_header.argtypes = (ctypes.c_char_p, ctypes.c_int)
    lib.qg_format_fields_header.restype = ctypes.c_int
    lib.qg_format_float.argtypes = (ctypes.c_float, ctypes.c_int, ctypes.c_char_p, ctypes.c_int)
    lib.qg_format_float.restype = ctypes.c_int
    if lib.qg_state_bytes() != ctypes.sizeof(QgState):
        raise RuntimeError(
            f"qg_state is {lib.qg_state_bytes()} bytes in C, {ctypes.sizeof(QgState)} in the "
            "ctypes mirror: update tests/firmware_support.py"
        )
    return lib


class CoreRun:
    """One C-core firmware instance driven like the Python twin."""

    def __init__(self, lib: ctypes.CDLL, kind: str) -> None:
        self.lib = lib
        self.state = QgState()
        if lib.qg_init(ctypes.byref(self.state), fw.firmware_kind(kind)) != 0:
            raise RuntimeError(f"qg_init refused firmware {kind!r}")
        self._adc = (ctypes.c_int16 * 7)()
        self._servo = (ctypes.c_int16 * 4)()
        self._tel = (ctypes.c_float * 21)()
        self._line = ctypes.create_string_buffer(512)

    def set_params(self, state: fw.FirmwareState) -> None:
        """Give the core the parameters baked into a twin's state (a parameter variant)."""
        p = self.state.params
        for i in range(4):
            p.gains[i][:] = [float(g) for g in state.gains[i]]
        for array in (layout.FLOAT_PARAMS, layout.INT_PARAMS):
            values = getattr(state, array.field)
            for _, index, slot in layout.numbered(array):
                if slot.c_name is None:
                    continue
                if slot.count > 1:
                    getattr(p, slot.c_name)[:] = values[index : index + slot.count].tolist()
                else:
                    setattr(p, slot.c_name, values[index].item())

    def calibrate(self, adc_samples: np.ndarray, mag_samples: np.ndarray) -> None:
        """Feed the boot readings and finish the calibration."""
        for row, mag in zip(adc_samples, mag_samples, strict=True):
            self._adc[:] = [int(v) for v in row]
            self.lib.qg_calibrate_add(ctypes.byref(self.state), self._adc, int(mag))
        self.lib.qg_calibrate_finish(ctypes.byref(self.state))

    def receive(self, data: bytes) -> int:
        """Bytes into the ring; returns how many were accepted."""
        buf = (ctypes.c_uint8 * max(len(data), 1)).from_buffer_copy(data or b"\0")
        return self.lib.qg_receive(ctypes.byref(self.state), buf, len(data))

    def tick(self, t_ms: int, adc: np.ndarray, mag: int) -> tuple[int, np.ndarray, np.ndarray]:
        """One tick: ``(flags, servo int64[4], telemetry float32[21])``."""
        self._adc[:] = [int(v) for v in adc]
        flags = self.lib.qg_tick(
            ctypes.byref(self.state), t_ms, self._adc, int(mag), self._servo, self._tel
        )
        servo = np.array(self._servo[:], dtype=np.int64)
        tel = np.array(self._tel[:], dtype=np.float32)
        return flags, servo, tel

    def format_line(self, flags: int, telemetry: np.ndarray) -> bytes:
        """The bytes of the lines a tick sends."""
        tel = (ctypes.c_float * 21)(*[float(v) for v in telemetry])
        n = self.lib.qg_format_line(flags, tel, self._line, len(self._line))
        if n < 0:
            raise RuntimeError("qg_format_line: buffer too small")
        return self._line.raw[:n]


def rest_readings(n: int, seed: int, gyro_sigma_counts: float = 0.57) -> np.ndarray:
    """``n`` ADC readings [int64, n x 7] of the vehicle at rest, motors off.

    The rest levels of MODEL.md, gyro noise of about the motors-off figure, rounded to counts;
    accelerometers quiet (0.01 m/s^2 rms is a tenth of a count).
    """
    s = NOMINAL.sensors
    rng = np.random.default_rng(seed)
    g = s.gyro_rest_count
    base = np.array([*s.accel_rest_count, g, g, g, s.adc_max_count], dtype=float)
    out = np.tile(base, (n, 1))
    out[:, 3:6] += rng.normal(0.0, gyro_sigma_counts, size=(n, 3))
    return np.clip(np.rint(out), 0, s.adc_max_count).astype(np.int64)


def range_count(height_m: float) -> int:
    """The range finder count whose firmware height is nearest to ``height_m`` [m] (level)."""
    s = NOMINAL.sensors
    count = s.range_numerator / (100.0 * height_m + s.range_offset_cm) - s.range_count_offset
    return int(np.clip(round(count), 0, s.adc_max_count))


def level_adc(height_m: float) -> np.ndarray:
    """One tick's readings [int64, 7] of the vehicle level and still at ``height_m`` [m]."""
    s = NOMINAL.sensors
    g = s.gyro_rest_count
    return np.array([*s.accel_rest_count, g, g, g, range_count(height_m)], dtype=np.int64)


class Twin:
    """A Python-twin firmware, calibrated at rest, ticked every 20 ms from ``t0_ms``."""

    def __init__(self, kind: str, seed: int = 0, t0_ms: int = 500, params=NOMINAL) -> None:
        self.kind = kind
        self.state = fw.new_firmware_state(kind, params)
        n = fw.boot_timeline(kind, params).calibration_readings
        fw.firmware_calibrate(self.state, rest_readings(n, seed), np.zeros(n, dtype=np.int64))
        self.servo = np.zeros(4, dtype=np.int64)
        self.tel = np.zeros(fw.FULL_FIELD_COUNT)
        self.t_ms = t0_ms

    def send(self, data: bytes) -> int:
        """Bytes into the receive ring."""
        return fw.firmware_receive(self.state, np.frombuffer(data, dtype=np.uint8))

    def tick(self, adc: np.ndarray | None = None, mag: int = 0) -> int:
        """One tick with ``adc`` (level at 0.058 m by default); returns the line flags."""
        if adc is None:
            adc = level_adc(NOMINAL.rest_height_m)
        flags = fw.firmware_tick(self.state, self.t_ms, adc, mag, self.servo, self.tel)
        self.t_ms += 20
        return int(flags)

    def value(self, name: str) -> float:
        """This tick's telemetry value ``name`` (FULL_FIELDS)."""
        return float(self.tel[FULL_FIELDS.index(name)])


class Flight(NamedTuple):
    """A closed-loop flight of the Python twin, with everything needed to replay it.

    ``cal_adc``/``cal_mag`` are the boot readings; per tick ``k``: ``t_ms[k]``,
    ``chunks[k]`` (the uplink bytes that arrived for the tick), ``adc[k]``, ``mag[k]``,
    and the twin's ``flags[k]``, ``servo[k]``, ``tel[k]``.
    """

    kind: str
    cal_adc: np.ndarray
    cal_mag: np.ndarray
    t_ms: np.ndarray
    chunks: list[bytes]
    adc: np.ndarray
    mag: np.ndarray
    flags: np.ndarray
    servo: np.ndarray
    tel: np.ndarray
    height_m: np.ndarray


def fly(kind: str, commands: list[tuple[float, bytes]], duration_s: float, seed: int) -> Flight:
    """Fly the twin in the simulator's plant (simulator.plant, simulator.sensors).

    ``commands`` are ``(t_s since power-on, bytes)``; bytes reach the receive buffer at the
    first tick at or after their time. The boot follows :func:`simulator.firmware.boot_timeline`
    (the vehicle at rest, motors off). Stepped from Python: slow but plain.
    """
    model = build_model((), NOMINAL)
    x = rest_state(NOMINAL, model)
    timeline = fw.boot_timeline(kind)
    n_cal = timeline.calibration_readings
    cal_noise = np.random.default_rng([seed, 1]).standard_normal((n_cal, NOISE_SIZE))
    cal_adc = np.zeros((n_cal, ADC_SIZE), dtype=np.int64)
    cal_mag = np.zeros(n_cal, dtype=np.int64)
    sample_at_rest(
        x,
        timeline.calibration_start_s,
        timeline.reading_period_s,
        model,
        cal_noise,
        cal_adc,
        cal_mag,
    )
    state = fw.new_firmware_state(kind)
    fw.firmware_calibrate(state, cal_adc, cal_mag)
    period_s = NOMINAL.firmware.period_s
    t0_s = timeline.first_tick_s
    n = round((duration_s - t0_s) / period_s)
    noise = standard_noise(seed, n)
    commands = sorted(commands, key=lambda c: c[0])
    chunks = [b""] * n
    for t_s, data in commands:
        k = max(0, math.ceil((t_s - t0_s) / period_s - 1e-9))
        if k < n:
            chunks[k] += data
    adc_all = np.zeros((n, ADC_SIZE), dtype=np.int64)
    mag_all = np.zeros(n, dtype=np.int64)
    flags = np.zeros(n, dtype=np.int64)
    servo_all = np.zeros((n, 4), dtype=np.int64)
    tel_all = np.zeros((n, fw.FULL_FIELD_COUNT))
    height = np.zeros(n)
    t_ms = np.zeros(n, dtype=np.int64)
    hist = np.zeros((SERVO_HISTORY, 4), dtype=np.int64)
    target = np.zeros(4)
    work = np.zeros((5, STATE_SIZE))
    dx = np.zeros(STATE_SIZE)
    servo = np.zeros(4, dtype=np.int64)
    for k in range(n):
        if chunks[k]:
            fw.firmware_receive(state, np.frombuffer(chunks[k], dtype=np.uint8))
        t_s = t0_s + k * period_s
        t_ms[k] = math.floor(t_s * 1000.0 + 0.5)
        mag_all[k] = sample(x, t_s, target, model, True, noise[k], adc_all[k], dx)
        height[k] = -x[X_POS + 2]
        flags[k] = fw.firmware_tick(state, t_ms[k], adc_all[k], mag_all[k], servo, tel_all[k])
        servo_all[k] = servo
        hist[k % SERVO_HISTORY] = servo
        plant_tick(x, k, t0_s, period_s, 20, hist, model, True, target, work)
    return Flight(
        kind, cal_adc, cal_mag, t_ms, chunks, adc_all, mag_all, flags, servo_all, tel_all, height
    )
