"""The firmware twin's memory layout, defined once: named slots of its parameter and state arrays.

:class:`simulator.firmware.FirmwareState` keeps a firmware instance in four flat arrays
(``fpar`` float32 parameters, ``ipar`` int64 parameters, ``fst`` float32 state, ``ist`` int64
state). Each array is a tuple of :class:`Slot` here, numbered in order by :func:`numbered`.
``tools/gen_firmware_layout.py`` writes the numbers into ``simulator/firmware.py`` as plain
integer constants (``_P_BASE = 0``, ...; numba folds module globals at compile time, and its
cache only notices changes to the kernel's own file) and writes the C core's ``qg_params``
struct (``firmware/core/qg_params.h``), whose fields are the float parameters then the integer
parameters in this very order: the host's ``set_params`` copies ``fpar`` into it slot by slot.
It also writes the C core's ``qg_state`` struct (``firmware/core/qg_state.h``): its
``qg_params``, the kind, every float state slot then every integer state slot under its
``c_name`` (C names them; the twin numbers them), then the receive ring the twin keeps in an
array of its own. tests/firmware_support.py builds its ctypes mirrors from the same slots.

This module is pure data: no numba, no numpy.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Slot:
    """One named run of array entries.

    Attributes
    ----------
    name : str
        The constant's name without its array prefix (``"BASE"`` -> ``_P_BASE``).
    count : int
        How many consecutive entries it takes.
    doc : str
        What it holds, with its unit: the comment beside the constant and the C field.
    c_name : str or None
        The C field it is: of ``qg_params`` for a parameter slot, of ``qg_state`` for a state
        slot; None if the C core keeps it elsewhere (the firmware kind is ``qg_state.kind``).
    c_type : str or None
        Its C type where it is not the array's (``uint32_t`` for a time in ms).
    """

    name: str
    count: int = 1
    doc: str = ""
    c_name: str | None = None
    c_type: str | None = None


@dataclass(frozen=True)
class SlotArray:
    """A flat array of the twin's state and its slots.

    Attributes
    ----------
    prefix : str
        The constants' prefix (``"_P_"``).
    size_name : str
        The name of the constant that holds the array's size (``"_NFPAR"``).
    field : str
        The :class:`FirmwareState` field (``"fpar"``).
    slots : tuple of Slot
        In array order.
    """

    prefix: str
    size_name: str
    field: str
    slots: tuple[Slot, ...]

    @property
    def size(self) -> int:
        """Entries in the array."""
        return sum(slot.count for slot in self.slots)


def numbered(array: SlotArray) -> tuple[tuple[str, int, Slot], ...]:
    """``(constant name, first index, slot)`` of every slot of ``array``, in order."""
    out = []
    index = 0
    for slot in array.slots:
        out.append((f"{array.prefix}{slot.name}", index, slot))
        index += slot.count
    return tuple(out)


FLOAT_PARAMS = SlotArray(
    "_P_",
    "_NFPAR",
    "fpar",
    (
        Slot("BASE", 4, "servo bases [us]", "servo_base_us"),
        Slot("PERIOD", 1, "Tin, the EKF's integration step [s]", "period_s"),
        Slot("Q", 3, "process noise diagonal", "q"),
        Slot("R_ACC_X", 1, "R[0][0] (theta from accelerometer x)", "r_acc_x"),
        Slot("R_ACC_Y", 1, "R[1][1] (phi from accelerometer y)", "r_acc_y"),
        Slot("R_COS", 1, "R[6][6]", "r_cos"),
        Slot("R_SIN", 1, "R[7][7]", "r_sin"),
        Slot("GRAVITY", 1, "the listing's 9.81: C[1][0] = -C[0][1]", "gravity"),
        Slot("CON", 1, "height low-pass coefficient exp(-0.02 / 0.005)", "height_lowpass"),
        Slot("WDIV", 1, "W's divisor: thesis 0.02 (the defect), v2 0.04 [s]", "w_divisor_s"),
        Slot("HBASE", 1, "h_ref = this + Throttle [m]", "height_base_m"),
        Slot(
            "LAND_ABOVE", 1, "the landing cut arms above this height [m]", "landing_armed_above_m"
        ),
        Slot("LAND_BELOW", 1, "... and stops the motors below it [m]", "landing_cut_below_m"),
        Slot("ARM_MAX", 1, "v2: ARM only with h_ref at or below this [m]", "arm_max_height_ref_m"),
        Slot("FS_STEP", 1, "v2: h_ref decrease per failsafe tick [m]", "failsafe_step_m"),
        Slot("RANGE_NUM", 1, "range finder: numerator [cm counts]", "range_numerator"),
        Slot("RANGE_COUNT_OFF", 1, "range finder: count offset [counts]", "range_count_offset"),
        Slot("RANGE_OFF_CM", 1, "range finder: distance offset [cm]", "range_offset_cm"),
        Slot("IDLE", 1, "v2: every motor's width while armed on the ground [us]", "ground_idle_us"),
    ),
)

INT_PARAMS = SlotArray(
    "_I_",
    "_NIPAR",
    "ipar",
    (
        Slot("KIND", 1, "firmware kind (qg_state.kind in C)"),
        Slot("AZ_OFFSET", 1, "counts added to the z accelerometer", "accel_z_offset_count"),
        Slot("FS_TIMEOUT_MS", 1, "v2: no valid packet for this long [ms]", "failsafe_timeout_ms"),
        Slot("HEADER_MS", 1, "v2: `#fields` repeated this often [ms]", "header_period_ms"),
        Slot("OFFSET_READINGS", 1, "boot calibration readings", "offset_readings"),
        Slot("RANGE_TICKS", 1, "range finder read every this many ticks: 2", "range_period_ticks"),
    ),
)

FLOAT_STATE = SlotArray(
    "_S_",
    "_NFST",
    "fst",
    (
        Slot("SV", 10, "sensor_value[0..9]", "sv"),
        Slot("X", 3, "phi, theta, psi [rad]", "x"),
        Slot("P", 3, "P diagonal; the off-diagonal entries stay 0 in the listing", "p"),
        Slot("W", 1, "vertical speed, NED (positive down) [m/s]", "w"),
        Slot("WX", 1, "the height filter's low-pass state [m]", "wx"),
        Slot("DFI", 1, "phi_ref [rad]", "d_fi"),
        Slot("DTETA", 1, "theta_ref [rad]", "d_teta"),
        Slot("THR", 1, "Throttle = h_ref - 0.5 [m]", "throttle"),
        Slot("OFF", 6, "v2 float offsets [counts]", "offset"),
        Slot("PSI_GAIN", 1, "this tick's gain on the psi innovation (diagnostic)", "psi_gain"),
    ),
)

INT_STATE = SlotArray(
    "_T_",
    "_NIST",
    "ist",
    (
        Slot("RANGE_PHASE", 1, "the listing's `flag`", "range_phase"),
        Slot("WX_STARTED", 1, "v2: Wx initialised from the first height", "wx_started"),
        Slot("LAND_ARMED", 1, "`anotherflag`", "landing_armed"),
        Slot("STOP", 1, "StopEngine: 1 = motors run", "stop_engine"),
        Slot("HEADING", 1, "int(magReading / 10) [deg]", "heading_deg"),
        Slot("KILL", 1, "v2: KILL latched", "kill_latched"),
        Slot("FAILSAFE", 1, "v2: failsafe latched (until KILL then ARM)", "failsafe"),
        Slot("LAST_PKT_MS", 1, "t_ms of the last valid packet [ms]", "last_packet_ms", "uint32_t"),
        Slot("PROFILE", 1, "telemetry profile (QG_PROFILE_BASIC or _FULL)", "profile"),
        Slot("DIVIDER", 1, "telemetry divider, 1..50", "divider"),
        Slot("SINCE_LINE", 1, "ticks since the last line", "ticks_since_line"),
        Slot("HDR_PENDING", 1, "a `#fields` line is due", "header_pending"),
        Slot(
            "LAST_HDR_MS", 1, "t_ms of the last `#fields` line [ms]", "last_header_ms", "uint32_t"
        ),
        Slot("PACKETS", 1, "packets handled", "packets"),
        Slot("STRAY", 1, "stray bytes", "stray_bytes"),
        Slot("UNKNOWN", 1, "packets with an unknown VAR", "unknown_var"),
        Slot("BAD_VALUE", 1, "known VAR, refused value", "bad_value"),
        Slot("ARM_REFUSED", 1, "v2: ARM refused (h_ref > 0.05 m or failsafe)", "arm_refused"),
        Slot("RX_OVERFLOW", 1, "bytes dropped, ring full", "rx_overflow"),
        Slot("RX_HEAD", 1, "ring: next write position", "rx_head"),
        Slot("RX_TAIL", 1, "ring: next read position", "rx_tail"),
        Slot("OFF_INT", 6, "thesis integer offsets [counts]", "offset_int"),
        Slot("CAL_SUM", 6, "v2 calibration sums [counts]", "cal_sum"),
        Slot("CAL_COUNT", 1, "calibration readings taken", "cal_count"),
        Slot("SERVO", 4, "last servo widths [us]", "servo_us"),
        Slot("TICKS", 1, "ticks run", "ticks"),
        Slot("LANDED", 1, "the landing cut fired (cleared by ARM)", "landed"),
        Slot(
            "ON_GROUND",
            1,
            "v2: armed on the ground at idle (decided after the uplink)",
            "on_ground",
        ),
    ),
)

#: Every slot array of FirmwareState, in its field order (the gains are a plain 4 x 8 array).
ARRAYS = (FLOAT_PARAMS, INT_PARAMS, FLOAT_STATE, INT_STATE)
