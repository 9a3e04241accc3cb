"""The flight program of thesis appendix A.4 as code: the ``thesis`` and ``v2`` firmwares.

The twin runs the listing's own arithmetic, not an idealisation of it. On the Arduino Mega
``double`` is a 32-bit float, so the listing computes in float32; so does this module,
operation by operation in the listing's order (numba compiles ``np.float32`` arithmetic to
single precision without reassociation or fused multiply-adds). ``firmware/core/qg_core.c``
is the same program in C99 for the real board; ``tests/test_firmware_core.py`` runs both on
the same readings and requires identical servo outputs.

Firmwares (``shared/spec/MODEL.md``, "Firmware"; ``PROTOCOL.md``):

``thesis``
    The listing exactly, its defects included: (1) no ``break`` after ``case 1``, so a roll
    packet also sets ``theta_ref = -D`` for that tick; (2) the psi covariance update multiplies
    the old ``P[2][2]`` (always 0) instead of ``P2[2][2]``, so the psi gain is the constant
    ``Q/(Q + R) = 0.0385`` per tick; (3) W divides by 0.02 s although heights come 40 ms apart;
    (4) ``Wx`` starts at 1 m, so the first W is about +45 m/s; (5) integer offsets, in effect
    the last calibration reading truncated. At most one uplink packet per tick; a stray byte
    costs the tick its packet. Motors run from boot. Telemetry: the basic line every tick.
``v2``
    The five defects fixed (Wx starts at the first height, float-mean offsets, W over 0.04 s,
    every complete packet handled each tick) and the protocol extensions: boots disarmed with
    the motors at 0 us; ARM (VAR 4 value 1) accepted only while ``h_ref <= 0.05 m``, clears the
    landing flags; KILL (VAR 4 value 0) stops the motors at once, latched until ARM;
    heartbeat failsafe: armed and no valid packet for 1.0 s -> the roll and pitch setpoints
    return to 0, ``h_ref`` ramps down at 0.2 m/s to 0 and the landing cut (armed by the
    failsafe) stops the motors below 0.15 m; the failsafe stays latched (setpoint packets and
    ARM refused) until KILL, then ARM; telemetry profiles basic/full, ``#fields`` header when
    the full profile is selected and every 5 s, divider 1..50; unknown VAR ignored and counted.
    Details this module settles: a valid packet is one with a known VAR (1..7), whatever its
    value (a refused value is counted in ``bad_value``); ARM while armed changes nothing (it
    would disarm the landing cut in flight); the `#fields` line waits for the next tick that
    sends a line when the divider skips ticks; a line goes out on every ``divider``-th tick.

Kernels, all ``numba.njit`` and callable from other compiled code (no Python objects, no
allocation per tick): :func:`firmware_calibrate`, :func:`firmware_receive`,
:func:`firmware_tick` and the accessors. State lives in a :class:`FirmwareState`, a NamedTuple
of numpy arrays; its parameters (gains, servo bases, noise, thresholds) are baked in from a
:class:`simulator.params.VehicleParams` by :func:`new_firmware_state`, so parameter variants
need no recompilation.

Conventions of a tick. ``adc = [ax, ay, az, gx, gy, gz, range]`` as ``analogRead`` returns
them (counts, 0..1023); ``mag_reading`` the HMC6352 heading word [tenths of degree, 0..3599];
``servo_out`` the four ``writeMicroseconds`` arguments [us]: ``(base_i - K_i . e) *
StopEngine`` truncated toward zero, 0 when stopped; ``telemetry_out`` the 21 full-profile
values in ``protocol.downlink.FULL_FIELDS`` order; the return value has bit
:data:`FLAG_BASIC` for a basic line, :data:`FLAG_FULL` for a full line and
:data:`FLAG_HEADER` for a ``#fields`` line before it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from quadgs.errors import QuadgsError
from quadgs.protocol import uplink
from quadgs.protocol.firmwares import TWIN_FIRMWARES
from quadgs.simulator.params import NOMINAL, VehicleParams

#: The firmwares this twin implements; a kind's number is its index here.
FIRMWARES = TWIN_FIRMWARES
KIND_THESIS = FIRMWARES.index("thesis")
KIND_V2 = FIRMWARES.index("v2")

FLAG_BASIC = 1
FLAG_FULL = 2
FLAG_HEADER = 4

#: The Arduino core's HardwareSerial receive ring: 128 bytes, at most 127 held (the head
#: never catches up with the tail); a byte arriving when it is full is dropped.
RX_SIZE = 128
RX_CAPACITY = RX_SIZE - 1
FULL_FIELD_COUNT = 21
ADC_CHANNELS = 7
OFFSET_CHANNELS = 6

# Uplink (PROTOCOL.md), as plain ints for the compiled code.
_START = int(uplink.START_BYTE)
_VAR_ROLL = int(uplink.Var.ROLL)
_VAR_PITCH = int(uplink.Var.PITCH)
_VAR_HEIGHT = int(uplink.Var.HEIGHT)
_VAR_MOTORS = int(uplink.Var.MOTORS)
_VAR_HEARTBEAT = int(uplink.Var.HEARTBEAT)
_VAR_PROFILE = int(uplink.Var.PROFILE)
_VAR_DIVIDER = int(uplink.Var.DIVIDER)
_MOTORS_KILL = int(uplink.MOTORS_KILL)
_MOTORS_ARM = int(uplink.MOTORS_ARM)
PROFILE_BASIC = int(uplink.PROFILE_BASIC)
PROFILE_FULL = int(uplink.PROFILE_FULL)
DIVIDER_MIN = int(uplink.DIVIDER_MIN)
DIVIDER_MAX = int(uplink.DIVIDER_MAX)
#: v2: the ``#fields`` header is repeated this often while the full profile runs [ms].
HEADER_PERIOD_MS = 5000

# The listing's literals, as the AVR compiler stores them (float32). They are code, not
# vehicle parameters: the conversions must round exactly as the C expressions do.
# params.sensors.accel_count_mps2 and gyro_count_radps are these chains in double precision.
_F0 = np.float32(0.0)
_F1 = np.float32(1.0)
_F_ADC_REF_V = np.float32(3.3)
_F_ADC_FULL = np.float32(1023.0)
_F_ACC_V_PER_G = np.float32(0.33)
_F_G = np.float32(9.81)
_F_GYRO_V_PER_DEGPS = np.float32(0.0033)
_F_PI = np.float32(math.pi)
_F_180 = np.float32(180.0)
_F_100 = np.float32(100.0)
_F_0_9 = np.float32(0.9)
_F_0_1 = np.float32(0.1)
_F_127 = np.float32(127.0)
_F_12_7 = np.float32(12.7)
_F_5 = np.float32(5.0)
# writeMicroseconds takes an AVR int (16 bits)
_INT16_MIN = -32768
_INT16_MAX = 32767

# float32 parameter slots (FirmwareState.fpar)
_P_BASE = 0  # 4 slots: servo bases [us]
_P_PERIOD = 4  # Tin [s]
_P_Q = 5  # 3 slots: process noise diagonal
_P_R_ACC_X = 8  # R[0][0]
_P_R_ACC_Y = 9  # R[1][1]
_P_R_COS = 10  # R[6][6]
_P_R_SIN = 11  # R[7][7]
_P_GRAVITY = 12  # C[1][0] = -C[0][1]
_P_CON = 13  # height low-pass coefficient exp(-0.02 / 0.005)
_P_WDIV = 14  # W's divisor [s]
_P_HBASE = 15  # h_ref = this + Throttle [m]
_P_LAND_ABOVE = 16
_P_LAND_BELOW = 17
_P_ARM_MAX = 18
_P_FS_STEP = 19  # h_ref decrease per tick in the failsafe [m]
_P_RANGE_NUM = 20
_P_RANGE_COUNT_OFF = 21
_P_RANGE_OFF_CM = 22
_NFPAR = 23

# int64 parameter slots (FirmwareState.ipar)
_I_KIND = 0
_I_AZ_OFFSET = 1  # counts added to the z accelerometer
_I_FS_TIMEOUT_MS = 2
_I_HEADER_MS = 3
_I_OFFSET_READINGS = 4
_I_RANGE_TICKS = 5  # the range finder is read every this many ticks (the listing: 2)
_NIPAR = 6

# float32 state slots (FirmwareState.fst)
_S_SV = 0  # 10 slots: sensor_value[0..9]
_S_X = 10  # 3 slots: phi, theta, psi [rad]
_S_P = 13  # 3 slots: P diagonal
_S_W = 16
_S_WX = 17
_S_DFI = 18
_S_DTETA = 19
_S_THR = 20
_S_OFF = 21  # 6 slots: v2 float offsets [counts]
_S_PSI_GAIN = 27  # this tick's gain on the psi innovation (diagnostic)
_NFST = 28

# int64 state slots (FirmwareState.ist)
_T_RANGE_PHASE = 0  # the listing's `flag`
_T_WX_STARTED = 1
_T_LAND_ARMED = 2  # `anotherflag`
_T_STOP = 3  # StopEngine
_T_HEADING = 4
_T_KILL = 5
_T_FAILSAFE = 6
_T_LAST_PKT_MS = 7
_T_PROFILE = 8
_T_DIVIDER = 9
_T_SINCE_LINE = 10
_T_HDR_PENDING = 11
_T_LAST_HDR_MS = 12
_T_PACKETS = 13
_T_STRAY = 14
_T_UNKNOWN = 15
_T_BAD_VALUE = 16
_T_ARM_REFUSED = 17
_T_RX_OVERFLOW = 18
_T_RX_HEAD = 19
_T_RX_TAIL = 20
_T_OFF_INT = 21  # 6 slots: thesis integer offsets
_T_CAL_SUM = 27  # 6 slots
_T_CAL_COUNT = 33
_T_SERVO = 34  # 4 slots
_T_TICKS = 38
_T_LANDED = 39  # the landing cut fired (cleared by ARM)
_NIST = 40

# Boot timing of the listing's setup() (not vehicle parameters: the program's own delays).
#: thesis: one calibration reading = 6 analogRead (~0.11 ms each) + magRead: 0.1 ms RAM
#: delay, the I2C "A" command and 2-byte read at 100 kHz (~0.3 ms), delay(10) -> ~11 ms,
#: which makes MODEL.md's "about 55 s" for 5000 readings.
THESIS_READING_PERIOD_S = 0.011
#: thesis: delay(5000) after each of the ESC arming writes 0 us and 1000 us.
THESIS_ESC_ARMING_DELAY_S = 5.0
THESIS_ESC_ARMING_US = (0, 1000, 1200)
#: v2: one calibration reading is 6 analogRead without the compass wait, ~1 ms.
V2_READING_PERIOD_S = 0.001
#: The status line setup() prints first (Serial.println; the listing's literal, trailing
#: space included).
BOOT_STATUS_LINE = "Calculating offset. Please wait "


class FirmwareError(QuadgsError, ValueError):
    """A firmware name or a firmware input that this module cannot use."""


class FirmwareState(NamedTuple):
    """The whole state of one firmware instance, as numpy arrays (numba-friendly).

    Attributes
    ----------
    gains : ndarray, float32[4, 8]
        LQR gains K, one row per motor, columns in the error order
        ``(W, p, q, r, h_ref - h, phi - phi_ref, theta - theta_ref, psi)``.
    fpar : ndarray, float32[23]
        Float parameters (servo bases, Tin, Q, R, thresholds, range finder constants).
    ipar : ndarray, int64[6]
        Integer parameters (kind, z offset count, failsafe and header periods [ms]).
    fst : ndarray, float32[28]
        Float state: sensor_value[0..9], X, P diagonal, W, Wx, setpoints, v2 offsets.
    ist : ndarray, int64[40]
        Integer state: flags, protocol state, counters, ring indices, thesis offsets.
    rx : ndarray, uint8[128]
        The uplink receive ring.
    """

    gains: np.ndarray
    fpar: np.ndarray
    ipar: np.ndarray
    fst: np.ndarray
    ist: np.ndarray
    rx: np.ndarray


def firmware_kind(kind: str) -> int:
    """The numeric kind of firmware ``kind`` (``"thesis"`` -> 0, ``"v2"`` -> 1).

    Raises
    ------
    FirmwareError
        If ``kind`` is not one of :data:`FIRMWARES`.
    """
    if kind not in FIRMWARES:
        raise FirmwareError(f"unknown firmware {kind!r}: expected one of {', '.join(FIRMWARES)}")
    return FIRMWARES.index(kind)


def new_firmware_state(kind: str, params: VehicleParams = NOMINAL) -> FirmwareState:
    """A firmware at power-up, before its offset calibration.

    Parameters
    ----------
    kind : str
        ``"thesis"`` or ``"v2"``.
    params : VehicleParams
        Source of the gains, servo bases, estimator tuning and thresholds (float32-rounded,
        as the AVR compiler rounds the listing's literals).

    Returns
    -------
    FirmwareState
        thesis: motors enabled (StopEngine = 1), Wx = 1 m; v2: disarmed, basic profile,
        divider 1. Offsets are zero until :func:`firmware_calibrate`.
    """
    k = firmware_kind(kind)
    fwp = params.firmware
    sensors = params.sensors
    gains = np.array(fwp.gains, dtype=np.float32)
    if gains.shape != (4, 8):
        raise FirmwareError(f"firmware gains must be 4 rows of 8, got shape {gains.shape}")
    fpar = np.zeros(_NFPAR, dtype=np.float32)
    fpar[_P_BASE : _P_BASE + 4] = np.array(fwp.servo_base_us, dtype=np.float32)
    fpar[_P_PERIOD] = np.float32(fwp.period_s)
    fpar[_P_Q : _P_Q + 3] = np.array(fwp.process_noise, dtype=np.float32)
    fpar[_P_R_ACC_X] = np.float32(fwp.measurement_noise[0])
    fpar[_P_R_ACC_Y] = np.float32(fwp.measurement_noise[1])
    fpar[_P_R_COS] = np.float32(fwp.measurement_noise[6])
    fpar[_P_R_SIN] = np.float32(fwp.measurement_noise[7])
    fpar[_P_GRAVITY] = _F_G
    fpar[_P_CON] = _height_lowpass(
        np.float32(fwp.period_s), np.float32(fwp.height_filter_time_constant_s)
    )
    range_dt_s = fwp.period_s * (sensors.range_period_ticks if k == KIND_V2 else 1)
    fpar[_P_WDIV] = np.float32(range_dt_s)
    fpar[_P_HBASE] = np.float32(fwp.height_base_m)
    fpar[_P_LAND_ABOVE] = np.float32(fwp.landing_armed_above_m)
    fpar[_P_LAND_BELOW] = np.float32(fwp.landing_cut_below_m)
    fpar[_P_ARM_MAX] = np.float32(fwp.arm_max_height_ref_m)
    fpar[_P_FS_STEP] = np.float32(fwp.failsafe_descent_mps * fwp.period_s)
    fpar[_P_RANGE_NUM] = np.float32(sensors.range_numerator)
    fpar[_P_RANGE_COUNT_OFF] = np.float32(sensors.range_count_offset)
    fpar[_P_RANGE_OFF_CM] = np.float32(sensors.range_offset_cm)
    ipar = np.zeros(_NIPAR, dtype=np.int64)
    ipar[_I_KIND] = k
    ipar[_I_AZ_OFFSET] = sensors.accel_z_firmware_offset_count
    ipar[_I_FS_TIMEOUT_MS] = round(fwp.failsafe_timeout_s * 1000.0)
    ipar[_I_HEADER_MS] = HEADER_PERIOD_MS
    ipar[_I_RANGE_TICKS] = sensors.range_period_ticks
    ipar[_I_OFFSET_READINGS] = (
        fwp.thesis_offset_readings if k == KIND_THESIS else fwp.v2_offset_readings
    )
    fst = np.zeros(_NFST, dtype=np.float32)
    # thesis defect (4): `float Wx=1;`
    fst[_S_WX] = _F1 if k == KIND_THESIS else _F0
    ist = np.zeros(_NIST, dtype=np.int64)
    ist[_T_STOP] = 1 if k == KIND_THESIS else 0
    ist[_T_PROFILE] = PROFILE_BASIC
    ist[_T_DIVIDER] = 1
    rx = np.zeros(RX_SIZE, dtype=np.uint8)
    return FirmwareState(gains, fpar, ipar, fst, ist, rx)


@njit(cache=True)
def _height_lowpass(period_s, time_constant_s):
    # con = exp(-0.02/0.005) in float: math.exp on a float32 is expf, as on the board.
    return math.exp(-period_s / time_constant_s)


# --------------------------------------------------------------------------------------
# calibration


@njit(cache=True)
def firmware_calibrate(state, adc_samples, mag_samples):
    """The boot offset calibration from readings taken at rest with the motors off.

    Parameters
    ----------
    state : FirmwareState
        Updated in place.
    adc_samples : ndarray, int64[n, 7]
        ``[ax, ay, az, gx, gy, gz, range]`` counts per reading, in the order taken.
    mag_samples : ndarray, int64[n]
        Compass words [tenths of degree]. The thesis reads them but never uses its compass
        offsets (``offset_value[6..7]`` are ints of |cos| < 1, i.e. 0); v2 does not read them.

    Notes
    -----
    thesis: per channel ``off = int(adc*0.9 + off*0.1)`` over every reading (5000 at boot),
    in float then truncated, which leaves in effect the last reading, truncated.
    v2: ``off = float(sum) / float(n)``, the mean (500 at boot); the sum is exact in int.
    """
    n = adc_samples.shape[0]
    ist = state.ist
    if state.ipar[_I_KIND] == KIND_THESIS:
        for k in range(n):
            for c in range(OFFSET_CHANNELS):
                v = (
                    np.float32(adc_samples[k, c]) * _F_0_9
                    + np.float32(ist[_T_OFF_INT + c]) * _F_0_1
                )
                ist[_T_OFF_INT + c] = _trunc_int(v)
        ist[_T_CAL_COUNT] += n
    else:
        for k in range(n):
            for c in range(OFFSET_CHANNELS):
                ist[_T_CAL_SUM + c] += adc_samples[k, c]
        ist[_T_CAL_COUNT] += n
        if ist[_T_CAL_COUNT] > 0:
            for c in range(OFFSET_CHANNELS):
                state.fst[_S_OFF + c] = np.float32(ist[_T_CAL_SUM + c]) / np.float32(
                    ist[_T_CAL_COUNT]
                )
    return n


@njit(cache=True)
def _trunc_int(v):
    # float -> int16 as the C conversion does for every value the firmware can produce;
    # NaN (never produced by finite readings) maps to 0 instead of undefined behaviour.
    if v != v:
        return 0
    if v <= np.float32(_INT16_MIN):
        return _INT16_MIN
    if v >= np.float32(_INT16_MAX):
        return _INT16_MAX
    return int(v)


# --------------------------------------------------------------------------------------
# uplink


@njit(cache=True)
def firmware_receive(state, data):
    """Append received uplink bytes to the 128-byte ring, as the UART interrupt does.

    Parameters
    ----------
    state : FirmwareState
        Updated in place.
    data : ndarray, uint8[:], or bytes
        Bytes in arrival order.

    Returns
    -------
    int
        How many were stored; the rest found the ring full (127 bytes) and were dropped.
    """
    ist = state.ist
    rx = state.rx
    stored = 0
    for k in range(len(data)):
        head = ist[_T_RX_HEAD]
        nxt = (head + 1) % RX_SIZE
        if nxt != ist[_T_RX_TAIL]:
            rx[head] = data[k]
            ist[_T_RX_HEAD] = nxt
            stored += 1
        else:
            ist[_T_RX_OVERFLOW] += 1
    return stored


@njit(cache=True)
def _rx_available(ist):
    return (ist[_T_RX_HEAD] - ist[_T_RX_TAIL] + RX_SIZE) % RX_SIZE


@njit(cache=True)
def _rx_peek(ist, rx, offset):
    return np.int64(rx[(ist[_T_RX_TAIL] + offset) % RX_SIZE])


@njit(cache=True)
def _rx_pop(ist, count):
    ist[_T_RX_TAIL] = (ist[_T_RX_TAIL] + count) % RX_SIZE


@njit(cache=True)
def _decode_d(value):
    # D_value_float = (float(Dvalue) - 127) / 12.7
    return (np.float32(value) - _F_127) / _F_12_7


@njit(cache=True)
def _receive_thesis(ist, fst, rx):
    # ReceiveData(): at most one packet per tick; a byte that is not 255 costs the tick.
    if _rx_available(ist) > 2:
        start = _rx_peek(ist, rx, 0)
        _rx_pop(ist, 1)
        if start == _START:
            var = _rx_peek(ist, rx, 0)
            value = _rx_peek(ist, rx, 1)
            _rx_pop(ist, 2)
            ist[_T_PACKETS] += 1
            d = _decode_d(value)
            if var == _VAR_ROLL:
                fst[_S_DFI] = d * _F_PI / _F_180
            # defect (1): case 1 falls through into case 2
            if _VAR_ROLL <= var <= _VAR_PITCH:
                fst[_S_DTETA] = -d * _F_PI / _F_180
            elif var == _VAR_HEIGHT:
                fst[_S_THR] = -d / _F_100 * _F_5
        else:
            ist[_T_STRAY] += 1


@njit(cache=True)
def _handle_v2(ist, fst, fpar, var, value, t_ms):
    if _VAR_ROLL <= var <= _VAR_HEIGHT:
        ist[_T_LAST_PKT_MS] = t_ms
        if ist[_T_FAILSAFE] != 0:
            return
        d = _decode_d(value)
        if var == _VAR_ROLL:
            fst[_S_DFI] = d * _F_PI / _F_180
        elif var == _VAR_PITCH:
            fst[_S_DTETA] = -d * _F_PI / _F_180
        else:
            fst[_S_THR] = -d / _F_100 * _F_5
    elif var == _VAR_MOTORS:
        ist[_T_LAST_PKT_MS] = t_ms
        if value == _MOTORS_KILL:
            ist[_T_STOP] = 0
            ist[_T_KILL] = 1
            ist[_T_FAILSAFE] = 0
        elif value == _MOTORS_ARM:
            if ist[_T_STOP] != 0:
                return  # already armed: keep the landing cut armed
            h_ref = fpar[_P_HBASE] + fst[_S_THR]
            if ist[_T_FAILSAFE] != 0 or h_ref > fpar[_P_ARM_MAX]:
                ist[_T_ARM_REFUSED] += 1
                return
            ist[_T_STOP] = 1
            ist[_T_KILL] = 0
            ist[_T_LAND_ARMED] = 0
            ist[_T_LANDED] = 0
        else:
            ist[_T_BAD_VALUE] += 1
    elif var == _VAR_HEARTBEAT:
        ist[_T_LAST_PKT_MS] = t_ms
    elif var == _VAR_PROFILE:
        ist[_T_LAST_PKT_MS] = t_ms
        if value == PROFILE_BASIC:
            ist[_T_PROFILE] = PROFILE_BASIC
        elif value == PROFILE_FULL:
            ist[_T_PROFILE] = PROFILE_FULL
            ist[_T_HDR_PENDING] = 1
        else:
            ist[_T_BAD_VALUE] += 1
    elif var == _VAR_DIVIDER:
        ist[_T_LAST_PKT_MS] = t_ms
        if value >= DIVIDER_MIN and value <= DIVIDER_MAX:
            ist[_T_DIVIDER] = value
        else:
            ist[_T_BAD_VALUE] += 1
    else:
        ist[_T_UNKNOWN] += 1


@njit(cache=True)
def _receive_v2(ist, fst, fpar, rx, t_ms):
    # Every complete packet in the ring; resynchronise on 255 (never a VAR or a VALUE).
    while True:
        n = _rx_available(ist)
        if n == 0:
            return
        if _rx_peek(ist, rx, 0) != _START:
            _rx_pop(ist, 1)
            ist[_T_STRAY] += 1
            continue
        if n < 2:
            return
        var = _rx_peek(ist, rx, 1)
        if var == _START:
            _rx_pop(ist, 1)
            ist[_T_STRAY] += 1
            continue
        if n < 3:
            return
        value = _rx_peek(ist, rx, 2)
        if value == _START:
            _rx_pop(ist, 2)
            ist[_T_STRAY] += 2
            continue
        _rx_pop(ist, 3)
        ist[_T_PACKETS] += 1
        _handle_v2(ist, fst, fpar, var, value, t_ms)


# --------------------------------------------------------------------------------------
# the tick


@njit(cache=True)
def firmware_tick(state, t_ms, adc, mag_reading, servo_out, telemetry_out):
    """One 20 ms pass of MainRoutine() at ``millis() = t_ms``.

    Parameters
    ----------
    state : FirmwareState
        Updated in place.
    t_ms : int
        millis() at the tick [ms].
    adc : ndarray, int64[7]
        ``[ax, ay, az, gx, gy, gz, range]`` analogRead counts.
    mag_reading : int
        HMC6352 heading word [tenths of degree].
    servo_out : ndarray, int64[4]
        Out: the writeMicroseconds values [us], 0 when stopped.
    telemetry_out : ndarray, float64[21]
        Out: the full-profile values (FULL_FIELDS order), float32 values widened.

    Returns
    -------
    int
        FLAG_BASIC | FLAG_FULL | FLAG_HEADER bits of the lines this tick sends.
    """
    # Helpers take the arrays, not the tuple: passing a tuple of arrays into a compiled
    # function costs a reference count update per array (about 50 ns a call here).
    gains, fpar, ipar, fst, ist, rx = state
    thesis = ipar[_I_KIND] == KIND_THESIS

    # sensor conversions, in the listing's evaluation order
    if thesis:
        d0 = np.float32(adc[0] - ist[_T_OFF_INT + 0])
        d1 = np.float32(-adc[1] + ist[_T_OFF_INT + 1])
        d2 = np.float32(adc[2] - ist[_T_OFF_INT + 2] + ipar[_I_AZ_OFFSET])
        d3 = np.float32(adc[3] - ist[_T_OFF_INT + 3])
        d4 = np.float32(adc[4] - ist[_T_OFF_INT + 4])
        d5 = np.float32(-adc[5] + ist[_T_OFF_INT + 5])
    else:
        d0 = np.float32(adc[0]) - fst[_S_OFF + 0]
        d1 = np.float32(-adc[1]) + fst[_S_OFF + 1]
        d2 = (np.float32(adc[2]) - fst[_S_OFF + 2]) + np.float32(ipar[_I_AZ_OFFSET])
        d3 = np.float32(adc[3]) - fst[_S_OFF + 3]
        d4 = np.float32(adc[4]) - fst[_S_OFF + 4]
        d5 = np.float32(-adc[5]) + fst[_S_OFF + 5]
    fst[_S_SV + 0] = d0 * _F_ADC_REF_V / _F_ADC_FULL / _F_ACC_V_PER_G * _F_G
    fst[_S_SV + 1] = d1 * _F_ADC_REF_V / _F_ADC_FULL / _F_ACC_V_PER_G * _F_G
    fst[_S_SV + 2] = d2 * _F_ADC_REF_V / _F_ADC_FULL / _F_ACC_V_PER_G * _F_G
    fst[_S_SV + 3] = d3 * _F_ADC_REF_V / _F_ADC_FULL / _F_GYRO_V_PER_DEGPS * _F_PI / _F_180
    fst[_S_SV + 4] = d4 * _F_ADC_REF_V / _F_ADC_FULL / _F_GYRO_V_PER_DEGPS * _F_PI / _F_180
    fst[_S_SV + 5] = d5 * _F_ADC_REF_V / _F_ADC_FULL / _F_GYRO_V_PER_DEGPS * _F_PI / _F_180
    # int(magReading/10): C division truncates toward zero
    heading_deg = abs(mag_reading) // 10
    if mag_reading < 0:
        heading_deg = -heading_deg
    ist[_T_HEADING] = heading_deg
    mag_rad = np.float32(heading_deg) * _F_PI / _F_180
    fst[_S_SV + 6] = math.cos(mag_rad)
    fst[_S_SV + 7] = math.sin(mag_rad)
    fst[_S_SV + 8] = _F0

    # height and the high-pass W, every other tick
    if ist[_T_RANGE_PHASE] == 0:
        h = (
            fpar[_P_RANGE_NUM] / (np.float32(adc[6]) + fpar[_P_RANGE_COUNT_OFF])
            - fpar[_P_RANGE_OFF_CM]
        ) / _F_100
        fst[_S_SV + 9] = h
        if not thesis and ist[_T_WX_STARTED] == 0:
            fst[_S_WX] = h
            ist[_T_WX_STARTED] = 1
        con = fpar[_P_CON]
        wx = fst[_S_WX]
        fst[_S_W] = (wx - h) / fpar[_P_WDIV]
        fst[_S_WX] = con * wx + (_F1 - con) * h
    # `flag=!flag;` for the listing's 2 ticks
    ist[_T_RANGE_PHASE] += 1
    if ist[_T_RANGE_PHASE] >= ipar[_I_RANGE_TICKS]:
        ist[_T_RANGE_PHASE] = 0

    # landing cut
    h = fst[_S_SV + 9]
    if h > fpar[_P_LAND_ABOVE]:
        ist[_T_LAND_ARMED] = 1
    if ist[_T_LAND_ARMED] == 1 and h < fpar[_P_LAND_BELOW]:
        if ist[_T_STOP] != 0:
            ist[_T_LANDED] = 1
        ist[_T_STOP] = 0

    _ekf(fst, fpar, thesis)

    if thesis:
        _receive_thesis(ist, fst, rx)
    else:
        _receive_v2(ist, fst, fpar, rx, t_ms)
        _failsafe(ist, fst, fpar, ipar, t_ms)

    # LQR: PWMi = sum_j K_ij e_j in the listing's order; servo = (base - PWMi) * StopEngine
    w = fst[_S_W]
    p = fst[_S_SV + 3]
    q = fst[_S_SV + 4]
    r = fst[_S_SV + 5]
    e_h = -fst[_S_SV + 9] + fpar[_P_HBASE] + fst[_S_THR]
    e_phi = fst[_S_X + 0] - fst[_S_DFI]
    e_theta = fst[_S_X + 1] - fst[_S_DTETA]
    psi = fst[_S_X + 2]
    stop = np.float32(ist[_T_STOP])
    g = gains
    for i in range(4):
        pwm = g[i, 0] * w
        pwm = pwm + g[i, 1] * p
        pwm = pwm + g[i, 2] * q
        pwm = pwm + g[i, 3] * r
        pwm = pwm + g[i, 4] * e_h
        pwm = pwm + g[i, 5] * e_phi
        pwm = pwm + g[i, 6] * e_theta
        pwm = pwm + g[i, 7] * psi
        us = _trunc_int((fpar[_P_BASE + i] - pwm) * stop)
        ist[_T_SERVO + i] = us
        servo_out[i] = us

    _write_telemetry(fst, ist, fpar, t_ms, heading_deg, telemetry_out)
    ist[_T_TICKS] += 1
    if thesis:
        return FLAG_BASIC
    return _telemetry_flags(ist, ipar, t_ms)


@njit(cache=True)
def _write_telemetry(fst, ist, fpar, t_ms, heading_deg, telemetry_out):
    # The only float64 of a tick: the float32 values widened for the caller.
    # t_ms travels as a float, like every field of the C core's telemetry array
    telemetry_out[0] = np.float64(np.float32(t_ms))
    telemetry_out[1] = np.float64(ist[_T_STOP])
    telemetry_out[2] = fst[_S_X + 0]
    telemetry_out[3] = fst[_S_X + 1]
    telemetry_out[4] = fst[_S_X + 2]
    telemetry_out[5] = fst[_S_SV + 9]
    telemetry_out[6] = fst[_S_W]
    telemetry_out[7] = fst[_S_SV + 3]
    telemetry_out[8] = fst[_S_SV + 4]
    telemetry_out[9] = fst[_S_SV + 5]
    telemetry_out[10] = fst[_S_SV + 0]
    telemetry_out[11] = fst[_S_SV + 1]
    telemetry_out[12] = fst[_S_SV + 2]
    telemetry_out[13] = np.float64(heading_deg)
    for i in range(4):
        telemetry_out[14 + i] = np.float64(ist[_T_SERVO + i])
    telemetry_out[18] = fst[_S_DFI]
    telemetry_out[19] = fst[_S_DTETA]
    telemetry_out[20] = fpar[_P_HBASE] + fst[_S_THR]


@njit(cache=True)
def _ekf(fst, fpar, thesis):
    # Three decoupled scalar filters; names as in the listing.
    g = fpar[_P_GRAVITY]
    c01 = -g
    c10 = g
    tin = fpar[_P_PERIOD]
    x0 = fst[_S_X + 0]
    x1 = fst[_S_X + 1]
    x2 = fst[_S_X + 2]
    y06 = math.cos(x2)
    y07 = -math.sin(x2)
    x02 = x2
    xu0 = x0 + tin * fst[_S_SV + 3]
    xu1 = x1 + tin * fst[_S_SV + 4]
    xu2 = x2 + tin * fst[_S_SV + 5]
    p2_00 = fst[_S_P + 0] + fpar[_P_Q + 0]
    p2_11 = fst[_S_P + 1] + fpar[_P_Q + 1]
    p2_22 = fst[_S_P + 2] + fpar[_P_Q + 2]
    c62 = -math.sin(xu2)
    c72 = -math.cos(xu2)
    t00 = _F1 / (p2_11 * g * g + fpar[_P_R_ACC_X])
    t11 = _F1 / (p2_00 * g * g + fpar[_P_R_ACC_Y])
    temp1 = p2_22 * c62 * c62 + fpar[_P_R_COS]
    temp2 = p2_22 * c62 * c72
    temp3 = p2_22 * c62 * c72
    temp4 = p2_22 * c72 * c72 + fpar[_P_R_SIN]
    det = temp1 * temp4 - temp3 * temp2
    t66 = temp4 / det
    t67 = -temp3 / det
    t76 = -temp2 / det
    t77 = temp1 / det
    kk10 = c01 * t00 * p2_11
    kk01 = c10 * t11 * p2_00
    kk26 = (c62 * t66 + c72 * t76) * p2_22
    kk27 = (c62 * t67 + c72 * t77) * p2_22
    fst[_S_X + 0] = xu0 + kk01 * (fst[_S_SV + 1] - xu0 * c10)
    fst[_S_X + 1] = xu1 + kk10 * (fst[_S_SV + 0] - xu1 * c01)
    fst[_S_X + 2] = (
        xu2
        + kk26 * (fst[_S_SV + 6] - (xu2 - x02) * c62 - y06)
        + kk27 * (fst[_S_SV + 7] - (xu2 - x02) * c72 - y07)
    )
    fst[_S_P + 0] = (_F1 - kk01 * c10) * p2_00
    fst[_S_P + 1] = (_F1 - kk10 * c01) * p2_11
    psi_factor = _F1 - c62 * kk26 - c72 * kk27
    # defect (2): the thesis multiplies the old P[2][2] (0 from boot on), not P2[2][2]
    fst[_S_P + 2] = psi_factor * (fst[_S_P + 2] if thesis else p2_22)
    fst[_S_PSI_GAIN] = c62 * kk26 + c72 * kk27


@njit(cache=True)
def _failsafe(ist, fst, fpar, ipar, t_ms):
    if (
        ist[_T_STOP] != 0
        and ist[_T_FAILSAFE] == 0
        and t_ms - ist[_T_LAST_PKT_MS] >= ipar[_I_FS_TIMEOUT_MS]
    ):
        ist[_T_FAILSAFE] = 1
        ist[_T_LAND_ARMED] = 1
        fst[_S_DFI] = _F0
        fst[_S_DTETA] = _F0
    if ist[_T_FAILSAFE] != 0:
        thr = fst[_S_THR] - fpar[_P_FS_STEP]
        if fpar[_P_HBASE] + thr < _F0:
            thr = -fpar[_P_HBASE]
        fst[_S_THR] = thr


@njit(cache=True)
def _telemetry_flags(ist, ipar, t_ms):
    ist[_T_SINCE_LINE] += 1
    if ist[_T_SINCE_LINE] < ist[_T_DIVIDER]:
        return 0
    ist[_T_SINCE_LINE] = 0
    if ist[_T_PROFILE] != PROFILE_FULL:
        return FLAG_BASIC
    flags = FLAG_FULL
    if ist[_T_HDR_PENDING] != 0 or t_ms - ist[_T_LAST_HDR_MS] >= ipar[_I_HEADER_MS]:
        flags |= FLAG_HEADER
        ist[_T_HDR_PENDING] = 0
        ist[_T_LAST_HDR_MS] = t_ms
    return flags


# --------------------------------------------------------------------------------------
# accessors


@njit(cache=True)
def firmware_setpoints(state):
    """``(phi_ref [rad], theta_ref [rad], h_ref [m])`` in use (float32 values)."""
    fst = state.fst
    return fst[_S_DFI], fst[_S_DTETA], state.fpar[_P_HBASE] + fst[_S_THR]


@njit(cache=True)
def firmware_armed(state):
    """True while StopEngine = 1 (motors commanded)."""
    return state.ist[_T_STOP] != 0


@njit(cache=True)
def firmware_landing_latched(state):
    """True once the landing cut stopped the motors (v2: until the next accepted ARM)."""
    return state.ist[_T_LANDED] != 0


@njit(cache=True)
def firmware_kill_latched(state):
    """True after KILL until the next accepted ARM (v2)."""
    return state.ist[_T_KILL] != 0


@njit(cache=True)
def firmware_failsafe_active(state):
    """True while the v2 heartbeat failsafe is latched (until KILL)."""
    return state.ist[_T_FAILSAFE] != 0


@njit(cache=True)
def firmware_profile(state):
    """Telemetry profile in use: PROFILE_BASIC (0) or PROFILE_FULL (1)."""
    return state.ist[_T_PROFILE]


@njit(cache=True)
def firmware_divider(state):
    """Telemetry divider in use: a line every this many ticks (1..50)."""
    return state.ist[_T_DIVIDER]


@njit(cache=True)
def firmware_unknown_var_count(state):
    """Packets whose VAR the firmware does not know (v2 counts them; thesis ignores)."""
    return state.ist[_T_UNKNOWN]


@njit(cache=True)
def firmware_psi_gain(state):
    """Gain [1] the last tick applied to the psi (compass) innovation."""
    return state.fst[_S_PSI_GAIN]


@njit(cache=True)
def firmware_attitude(state):
    """EKF estimate ``(phi, theta, psi)`` [rad] (float32 values)."""
    fst = state.fst
    return fst[_S_X + 0], fst[_S_X + 1], fst[_S_X + 2]


def firmware_offsets(state: FirmwareState) -> np.ndarray:
    """The offsets in use [counts], float64[6] (thesis: its ints; v2: the float means)."""
    if state.ipar[_I_KIND] == KIND_THESIS:
        return state.ist[_T_OFF_INT : _T_OFF_INT + OFFSET_CHANNELS].astype(np.float64)
    return state.fst[_S_OFF : _S_OFF + OFFSET_CHANNELS].astype(np.float64)


def firmware_counters(state: FirmwareState) -> dict[str, int]:
    """Protocol counters: packets, stray bytes, unknown VAR, bad values, ARM refused, overflow."""
    ist = state.ist
    return {
        "packets": int(ist[_T_PACKETS]),
        "stray_bytes": int(ist[_T_STRAY]),
        "unknown_var": int(ist[_T_UNKNOWN]),
        "bad_value": int(ist[_T_BAD_VALUE]),
        "arm_refused": int(ist[_T_ARM_REFUSED]),
        "rx_overflow": int(ist[_T_RX_OVERFLOW]),
        "rx_pending": int(_rx_available(ist)),
        "ticks": int(ist[_T_TICKS]),
    }


# --------------------------------------------------------------------------------------
# boot


@dataclass(frozen=True)
class BootTimeline:
    """What setup() does before the first tick, with times from power-up.

    Attributes
    ----------
    kind : str
        ``"thesis"`` or ``"v2"``.
    status_lines : tuple of (float, str)
        ``(t_s, text)`` of each line printed (Serial.println, so ``text + "\\r\\n"``).
    calibration_start_s : float
        When the first offset reading is taken [s].
    calibration_readings : int
        How many readings at rest feed :func:`firmware_calibrate`.
    reading_period_s : float
        Time between readings [s]; reading k is taken at ``calibration_start_s + k *
        reading_period_s``.
    servo_writes : tuple of (float, tuple of 4 int)
        ``(t_s, (us1, us2, us3, us4))`` written to the ESCs during setup() [us]; a width
        holds until the next write (0 = no pulse). Before the first write no pulse is sent.
    first_tick_s : float
        When loop() runs MainRoutine() for the first time [s]; ticks follow every period.
    """

    kind: str
    status_lines: tuple[tuple[float, str], ...]
    calibration_start_s: float
    calibration_readings: int
    reading_period_s: float
    servo_writes: tuple[tuple[float, tuple[int, int, int, int]], ...]
    first_tick_s: float

    @property
    def duration_s(self) -> float:
        """Power-up to the first tick [s]."""
        return self.first_tick_s

    def reading_times_s(self) -> np.ndarray:
        """Time of each calibration reading [s], float64[calibration_readings]."""
        k = np.arange(self.calibration_readings, dtype=np.float64)
        return self.calibration_start_s + k * self.reading_period_s


def boot_timeline(kind: str, params: VehicleParams = NOMINAL) -> BootTimeline:
    """The boot of firmware ``kind``: status line, offset readings, ESC writes, first tick.

    thesis (A.4 setup()): ``Serial.println("Calculating offset. Please wait ")`` at 0 s;
    5000 readings every ~11 ms (each waits 10 ms for the compass) = 55 s; then the ESC
    arming writes 0 us, 1000 us after 5 s, 1200 us after another 5 s (the listing attaches
    only servo1; the twin drives all four); the loop starts at once: first tick at 65 s,
    with the motors running (StopEngine = 1).

    v2: 0 us on all four from power-up, the same status line, 500 readings every ~1 ms
    (no compass wait) = 0.5 s; the first tick at 0.5 s, disarmed.

    Parameters
    ----------
    kind : str
        ``"thesis"`` or ``"v2"``.
    params : VehicleParams
        Source of the reading counts (``params.firmware.*_offset_readings``).

    Returns
    -------
    BootTimeline
    """
    k = firmware_kind(kind)
    fwp = params.firmware
    status = ((0.0, BOOT_STATUS_LINE),)
    if k == KIND_THESIS:
        n = fwp.thesis_offset_readings
        cal_end_s = n * THESIS_READING_PERIOD_S
        writes = tuple(
            (cal_end_s + j * THESIS_ESC_ARMING_DELAY_S, (us, us, us, us))
            for j, us in enumerate(THESIS_ESC_ARMING_US)
        )
        first_tick_s = cal_end_s + (len(THESIS_ESC_ARMING_US) - 1) * THESIS_ESC_ARMING_DELAY_S
        return BootTimeline(kind, status, 0.0, n, THESIS_READING_PERIOD_S, writes, first_tick_s)
    n = fwp.v2_offset_readings
    return BootTimeline(
        kind,
        status,
        0.0,
        n,
        V2_READING_PERIOD_S,
        ((0.0, (0, 0, 0, 0)),),
        n * V2_READING_PERIOD_S,
    )
