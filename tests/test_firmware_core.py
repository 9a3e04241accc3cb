"""The C firmware core (firmware/core) against the Python twin, tick by tick, and its lines.

The core is compiled for the host (gcc -O2 -ffp-contract=off) into a temporary directory and
loaded with ctypes. Both sides compute in float32 in the same order and call the same libm
functions (numba lowers math.sin/cos/exp on float32 to glibc's sinf/cosf/expf, the host
build calls them directly), so the expected difference is zero: servo widths, flags and
lines must be identical; the float telemetry (attitude included) may differ by at most
``ULP_TOLERANCE`` units in the last place, the margin for a libm whose float functions
differ by an ulp (measured here: 0 ulp over whole flights).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import dataclasses
import math
import shutil
import subprocess

import numpy as np
import pytest
from firmware_support import (
    CORE_DIR,
    CoreRun,
    Flight,
    Twin,
    build_core,
    fly,
    level_adc,
    rest_readings,
)
from numba import njit

from quadgs.protocol.downlink import (
    FIELD_DECIMALS,
    FULL_FIELDS,
    format_arduino_float,
    format_basic,
    format_fields_header,
    format_full,
)
from quadgs.protocol.uplink import (
    Var,
    arm_packet,
    divider_packet,
    encode,
    heartbeat_packet,
    height_ref_to_value,
    kill_packet,
    pitch_ref_to_value,
    profile_packet,
    roll_ref_to_value,
)
from quadgs.simulator import firmware as fw
from quadgs.simulator import firmware_layout as layout
from quadgs.simulator.params import NOMINAL

ULP_TOLERANCE = 4


@njit(cache=True)
def _numba_float32_functions(x, out):
    for i in range(x.size):
        out[0, i] = math.sin(x[i])
        out[1, i] = math.cos(x[i])
        out[2, i] = math.exp(x[i])


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return build_core(tmp_path_factory.mktemp("qg_core"))


def _station_stream(t_start_s: float, t_end_s: float, thesis: bool) -> list[tuple[float, bytes]]:
    """Setpoints as the station sends them: a climb to 0.5 m, roll and pitch steps, landing."""
    out = []
    t, k = t_start_s, 0
    while t < t_end_s:
        rel = t - t_start_s
        h = min(0.5, 0.1 * rel) if rel < 0.8 * (t_end_s - t_start_s) else 0.0
        roll = 0.05 if 15 <= rel < 22 else (-0.05 if 22 <= rel < 29 else 0.0)
        pitch = 0.05 if 32 <= rel < 38 else 0.0
        packets = (
            encode(Var.ROLL, roll_ref_to_value(roll)),
            encode(Var.PITCH, pitch_ref_to_value(pitch)),
            encode(Var.HEIGHT, height_ref_to_value(h)),
        )
        if thesis:  # one packet per 25 ms at most, round robin
            out.append((t, packets[k % 3]))
            t += 0.04
        else:
            out.append((t, b"".join(packets) + heartbeat_packet(k)))
            t += 0.05
        k += 1
    return out


@pytest.fixture(scope="module")
def v2_flight() -> Flight:
    cmds = [(0.0, profile_packet(1)), (0.6, encode(Var.HEIGHT, 254)), (0.7, arm_packet())]
    cmds += _station_stream(1.0, 100.0, thesis=False)
    cmds += [
        (60.0, divider_packet(3)),
        (63.0, divider_packet(1)),
        (75.0, b"\x01\x02\xff\xff\x07"),  # stray bytes and a broken packet
        (76.0, encode(9, 1) + encode(Var.PROFILE, 7)),  # unknown VAR, bad value
        (100.0, kill_packet()),
        (100.5, encode(Var.HEIGHT, 254) + arm_packet()),
        # then silence: the failsafe lands the vehicle armed on the floor
    ]
    return fly("v2", cmds, 120.0, seed=5)


@pytest.fixture(scope="module")
def thesis_flight() -> Flight:
    boot_s = fw.boot_timeline("thesis").first_tick_s
    cmds = _station_stream(boot_s + 0.5, boot_s + 45.0, thesis=True)
    cmds += [(boot_s + 20.0, b"\x05")]  # a stray byte: one lost tick
    return fly("thesis", cmds, boot_s + 50.0, seed=6)


def _ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in float32 units in the last place (0 for equal values, +0 and -0 alike)."""
    ia = a.astype(np.float32).view(np.int32).astype(np.int64)
    ib = b.astype(np.float32).view(np.int32).astype(np.int64)
    ia = np.where(ia < 0, -(ia & 0x7FFFFFFF), ia)
    ib = np.where(ib < 0, -(ib & 0x7FFFFFFF), ib)
    return np.abs(ia - ib)


def _python_lines(flags: int, tel: np.ndarray) -> bytes:
    out = b""
    if flags & fw.FLAG_HEADER:
        out += format_fields_header()
    if flags & fw.FLAG_FULL:
        out += format_full(tel)
    if flags & fw.FLAG_BASIC:
        out += format_basic(tel[FULL_FIELDS.index("z")], tel[FULL_FIELDS.index("w")])
    return out


def _replay(lib, flight: Flight) -> dict[str, int]:
    core = CoreRun(lib, flight.kind)
    core.calibrate(flight.cal_adc, flight.cal_mag)
    worst_ulp = 0
    lines = 0
    for k in range(flight.t_ms.size):
        if flight.chunks[k]:
            assert core.receive(flight.chunks[k]) == len(flight.chunks[k])
        flags, servo, tel = core.tick(int(flight.t_ms[k]), flight.adc[k], int(flight.mag[k]))
        assert flags == flight.flags[k], f"tick {k}: flags"
        np.testing.assert_array_equal(servo, flight.servo[k], err_msg=f"tick {k}: servo")
        ulps = _ulps(tel, flight.tel[k])
        assert ulps.max() <= ULP_TOLERANCE, f"tick {k}: {ulps}"
        worst_ulp = max(worst_ulp, int(ulps.max()))
        if flags:
            assert core.format_line(flags, tel) == _python_lines(flags, flight.tel[k])
            lines += 1
    return {"worst_ulp": worst_ulp, "lines": lines, "packets": core.state.packets}


def test_host_core_flies_the_v2_flight_of_the_twin_tick_by_tick(lib, v2_flight):
    f = v2_flight
    airborne = f.height_m > 0.3
    assert airborne.sum() > 2000  # it took off, and
    assert f.height_m[-1] < 0.07  # it landed
    assert np.all(f.servo[-100:] == 0)  # the failsafe stopped it
    result = _replay(lib, f)
    assert result["worst_ulp"] <= ULP_TOLERANCE  # 0 measured here
    assert result["lines"] > 5000
    assert np.any(f.flags & fw.FLAG_HEADER)
    assert np.any(f.flags == 0)  # the divider skipped ticks


def test_host_core_flies_the_thesis_flight_of_the_twin_tick_by_tick(lib, thesis_flight):
    f = thesis_flight
    assert np.all(f.servo[0] > 2000)  # full throttle from the first W
    assert (f.height_m > 0.3).sum() > 500
    result = _replay(lib, f)
    assert result["worst_ulp"] <= ULP_TOLERANCE  # 0 measured here
    assert result["lines"] == f.t_ms.size


def test_host_core_idles_on_the_ground_and_lifts_off_like_the_twin(lib):
    # armed with the stick down for 6 s (idle widths, the still estimate), then a climb
    cmds = [(0.6, encode(Var.HEIGHT, height_ref_to_value(0.0))), (0.7, arm_packet())]
    cmds += [(0.8 + 0.2 * k, heartbeat_packet(k)) for k in range(60)]
    cmds += _station_stream(6.5, 12.0, thesis=False)
    f = fly("v2", cmds, 12.0, seed=7)
    idle = np.all(f.servo == NOMINAL.firmware.ground_idle_us, axis=1)
    assert idle.sum() > 250  # > 5 s at idle
    assert f.height_m.max() > 0.25  # and then it flew
    result = _replay(lib, f)
    assert result["worst_ulp"] <= ULP_TOLERANCE  # 0 measured here


def test_numba_float32_sin_cos_exp_are_libms_sinf_cosf_expf():
    # the reason the twin and the host core can agree bit for bit
    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(-7, 7, 3000), rng.uniform(-80, 80, 1000)]).astype(np.float32)
    ours = np.zeros((3, x.size), dtype=np.float32)
    _numba_float32_functions(x, ours)
    for row, name in enumerate(("sinf", "cosf", "expf")):
        f = getattr(libm, name)
        f.restype, f.argtypes = ctypes.c_float, (ctypes.c_float,)
        theirs = np.array([f(float(v)) for v in x], dtype=np.float32)
        assert _ulps(ours[row], theirs).max() == 0, name


@pytest.mark.parametrize("kind", fw.FIRMWARES)
def test_core_defaults_are_the_twins_parameters(lib, kind):
    core = CoreRun(lib, kind)
    p = core.state.params
    state = fw.new_firmware_state(kind)
    np.testing.assert_array_equal(np.ctypeslib.as_array(p.gains), state.gains)
    # every parameter slot the C struct keeps, by the layout both are generated from
    for array in (layout.FLOAT_PARAMS, layout.INT_PARAMS):
        values = getattr(state, array.field)
        for name, index, slot in layout.numbered(array):
            if slot.c_name is None:
                continue
            raw = getattr(p, slot.c_name)
            c_value = np.array(raw[:] if slot.count > 1 else [raw], dtype=values.dtype)
            np.testing.assert_array_equal(c_value, values[index : index + slot.count], name)
    assert p.offset_readings == fw.boot_timeline(kind).calibration_readings
    assert p.range_period_ticks == state.ipar[fw._I_RANGE_TICKS]
    assert core.state.stop_engine == int(fw.firmware_armed(state))
    assert core.state.wx == state.fst[fw._S_WX]


@pytest.mark.parametrize("kind", fw.FIRMWARES)
def test_core_and_twin_agree_on_a_parameter_variant(lib, kind):
    fwp = NOMINAL.firmware
    variant = dataclasses.replace(
        NOMINAL,
        firmware=dataclasses.replace(
            fwp,
            gains=tuple(tuple(0.9 * g for g in row) for row in fwp.gains),
            servo_base_us=(1260, 1255, 1270, 1330),
            process_noise=(1e-4, 1e-4, 5e-4),
            failsafe_timeout_s=0.5,
            height_base_m=0.4,
        ),
        sensors=dataclasses.replace(NOMINAL.sensors, range_numerator=15000.0, range_period_ticks=3),
    )
    twin = Twin(kind, params=variant)
    core = CoreRun(lib, kind)
    core.set_params(twin.state)
    n = fw.boot_timeline(kind, variant).calibration_readings
    cal = rest_readings(n, seed=0)
    core.calibrate(cal, np.zeros(n, dtype=np.int64))
    rng = np.random.default_rng(4)
    twin.send(encode(Var.HEIGHT, 254) + arm_packet())
    core.receive(encode(Var.HEIGHT, 254) + arm_packet())
    for k in range(400):
        adc = level_adc(0.3 + 0.2 * np.sin(k / 40)) + rng.integers(-15, 16, 7) * (np.arange(7) < 6)
        mag = int(rng.integers(0, 3600))
        if k == 5:
            twin.send(encode(Var.HEIGHT, 100))
            core.receive(encode(Var.HEIGHT, 100))
        t_ms = twin.t_ms
        flags = twin.tick(adc, mag)
        c_flags, servo, tel = core.tick(t_ms, adc, mag)
        assert c_flags == flags
        np.testing.assert_array_equal(servo, twin.servo)
        np.testing.assert_array_equal(tel, twin.tel.astype(np.float32))
    assert fw.firmware_failsafe_active(twin.state) == (kind == "v2")  # after 0.5 s


def _special_values(rng: np.random.Generator, decimals: int, n: int) -> np.ndarray:
    """Values on and beside the rounding boundaries of ``decimals``, and plain random ones."""
    step = 10.0**-decimals
    k = rng.integers(-20000, 20000, n)
    on_half = (k + 0.5) * step
    nudged = on_half * (1 + rng.choice([-1, 1], n) * 2e-7)
    spread = rng.standard_normal(n) * 10.0 ** rng.uniform(-4, 6, n)
    extra = np.array([0.0, -0.0, 1e-9, -1e-9, 0.5, -0.5, 1.5, 2.5, -2.5, 4e9, -4e9])
    return np.concatenate([on_half, nudged, spread, extra]).astype(np.float32)


def test_formatted_lines_are_byte_identical_to_protocol_downlink(lib):
    rng = np.random.default_rng(2)
    core = CoreRun(lib, "v2")
    buf = ctypes.create_string_buffer(512)
    for digits in (0, 2, 3, 4):
        for value in _special_values(rng, digits, 300):
            n = lib.qg_format_float(float(value), digits, buf, 512)
            assert buf.raw[:n].decode() == format_arduino_float(float(value), digits), value
    decimals = [FIELD_DECIMALS[name] for name in FULL_FIELDS]
    columns = [_special_values(rng, d, 60) for d in decimals]
    rows = np.array([rng.permutation(c)[:200] for c in columns]).T
    rows[:, 0] = np.abs(np.rint(rows[:, 0]))  # millis() is whole and positive
    for row in rows:
        full = lib.qg_format_full((ctypes.c_float * 21)(*row), buf, 512)
        assert buf.raw[:full] == format_full(row.astype(np.float64)), row
        line = core.format_line(fw.FLAG_BASIC, row)
        assert line == format_basic(float(row[5]), float(row[6]))
    assert core.format_line(fw.FLAG_HEADER | fw.FLAG_FULL, rows[0]) == (
        format_fields_header() + format_full(rows[0].astype(np.float64))
    )
    assert lib.qg_format_full((ctypes.c_float * 21)(*rows[0]), buf, 20) == -1
    nan_row = rows[0].copy()
    nan_row[2] = np.nan
    assert core.format_line(fw.FLAG_FULL, nan_row) == format_full(nan_row.astype(np.float64))


def test_core_init_refuses_an_unknown_kind(lib):
    state = CoreRun(lib, "thesis").state
    assert lib.qg_init(ctypes.byref(state), 7) == -1
    assert state.kind == fw.KIND_V2


def test_core_receive_ring_drops_what_does_not_fit(lib):
    core = CoreRun(lib, "thesis")
    assert core.receive(bytes(200)) == fw.RX_CAPACITY
    assert core.state.rx_overflow == 200 - fw.RX_CAPACITY


STRICT = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wdouble-promotion", "-Werror")


def _compile(out_dir) -> tuple[str, ...]:
    return ("-c", str(CORE_DIR / "qg_core.c"), "-o", str(out_dir / "qg_core.o"))


def test_core_is_float_only_c99_on_the_host(tmp_path):
    # -Wdouble-promotion flags any double arithmetic (a literal without f, a double libm call)
    result = subprocess.run(
        ["gcc", *STRICT, "-Wconversion", "-O2", "-ffp-contract=off", *_compile(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr


@pytest.mark.avr
@pytest.mark.parametrize("mcu", ["atmega1280", "atmega2560"])
def test_core_compiles_for_the_mega_without_warnings(tmp_path, mcu):
    avr_gcc = shutil.which("avr-gcc")
    if avr_gcc is None:
        pytest.skip("avr-gcc is not installed")
    result = subprocess.run(
        [avr_gcc, *STRICT, f"-mmcu={mcu}", "-Os", "-ffp-contract=off", *_compile(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
