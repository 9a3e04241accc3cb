"""MAVLink telemetry logs (``.tlog``): what Mission Planner and QGroundControl record.

A tlog is the ground station's copy of the telemetry stream: each MAVLink frame (v1 or v2)
after the 8-byte big-endian time [us since 1970] at which the station received it. The
frames are cut here by their own length fields and decoded with pymavlink's MAVLink 2
dialect (which reads v1 frames too), only for the message types the flight table uses;
bytes that are no frame (a cut write, a link's noise) are skipped and counted.

Only the vehicle is read: the system and component whose HEARTBEAT names an autopilot and
is not a ground station (a tlog holds the station's own heartbeats and, on a shared link,
other vehicles'). Times: the vehicle's own clock (``time_boot_ms``, ``time_usec``) where a
message carries it, moved onto the station's clock by their median offset, so the times a
radio link jitters are not differentiated; the station's receive time for the others.
"""

from __future__ import annotations

import os
import struct
from collections import Counter, defaultdict
from collections.abc import Mapping
from dataclasses import replace

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import all as mavlink

from quadgs.importers.ardupilot_frames import frame_geometry
from quadgs.importers.errors import LogImportError
from quadgs.importers.files import Progress, open_binary
from quadgs.importers.mav_types import MULTIROTOR_TYPES
from quadgs.importers.rotations import euler_to_quat
from quadgs.importers.table import Event, FlightTable, Series, VehicleFacts

#: A frame's first byte: MAVLink 1 and MAVLink 2.
MAGIC_V1, MAGIC_V2 = 0xFE, 0xFD
#: MAVLink 2's incompatibility flag of a signed frame (13 bytes of signature follow).
SIGNED = 0x01
#: Standard gravity [m/s^2]: ArduPilot's RAW_IMU and every SCALED_IMU are in milli-g.
G_MPS2 = 9.80665
#: MAV_MODE_FLAG_SAFETY_ARMED in HEARTBEAT.base_mode.
ARMED_FLAG = 128
#: MAV_TYPEs of no vehicle at all (a ground station, a gimbal, a camera, ...).
NOT_VEHICLES = frozenset({5, 6, 18, 26, 27, 30, 31, 32, 33, 34, 36, 37, 38, 39, 40, 41, 42})
#: MAV_AUTOPILOT_INVALID: a component that is no flight controller.
AUTOPILOT_INVALID = 8
#: A tlog's receive time must fall between these years' starts [s since 1970] (2000-2100).
PLAUSIBLE_T_S = (946_684_800.0, 4_102_444_800.0)
#: The vehicle's own clock going back by more than this [s] is a reboot.
REBOOT_S = 10.0
#: A frame seen again within this [s] is the same frame logged twice (the sequence number
#: wraps every 256 frames, so a repeat of an unchanged HEARTBEAT with the same number takes
#: over 128 frames a second).
DUPLICATE_S = 2.0
#: The message types the flight table uses.
USED = (
    "HEARTBEAT",
    "SYS_STATUS",
    "BATTERY_STATUS",
    "PARAM_VALUE",
    "ATTITUDE",
    "ATTITUDE_QUATERNION",
    "SCALED_IMU",
    "RAW_IMU",
    "HIGHRES_IMU",
    "SCALED_PRESSURE",
    "VFR_HUD",
    "LOCAL_POSITION_NED",
    "SERVO_OUTPUT_RAW",
    "VIBRATION",
    "EXTENDED_SYS_STATE",
    "DISTANCE_SENSOR",
    "STATUSTEXT",
    "SIMSTATE",
)
_IDS = {getattr(mavlink, f"MAVLINK_MSG_ID_{name}"): name for name in USED}


def is_tlog(head: bytes) -> bool:
    """Whether ``head`` (a file's first bytes) starts like a tlog: a plausible receive time
    and a MAVLink frame's magic, twice in a row."""
    at = 0
    for _ in range(2):
        if len(head) < at + 10:
            return False
        (t_us,) = struct.unpack(">Q", head[at : at + 8])
        if not PLAUSIBLE_T_S[0] < t_us * 1e-6 < PLAUSIBLE_T_S[1]:
            return False
        length = _frame_length(head, at + 8)
        if length is None:
            return False
        at += 8 + length
    return True


def _frame_length(buf: bytes, at: int) -> int | None:
    """Length [bytes] of the frame starting at ``at``, or None if no frame starts there."""
    magic = buf[at]
    if magic == MAGIC_V1:
        return 8 + buf[at + 1]
    if magic == MAGIC_V2:
        return 12 + buf[at + 1] + (13 if buf[at + 2] & SIGNED else 0)
    return None


def _msgid(buf: bytes, at: int) -> int:
    if buf[at] == MAGIC_V1:
        return buf[at + 5]
    return buf[at + 7] | buf[at + 8] << 8 | buf[at + 9] << 16


def _frames(data: bytes) -> tuple[list[tuple[float, object]], int, int]:
    """Decoded frames of the used types as (receive time [s], message), the count of bytes
    that were no frame and of frames logged twice."""
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    out: list[tuple[float, object]] = []
    seen: dict[bytes, float] = {}
    skipped = duplicates = at = 0
    n = len(data)
    while at + 10 <= n:
        length = _frame_length(data, at + 8)
        (t_us,) = struct.unpack(">Q", data[at : at + 8])
        plausible = PLAUSIBLE_T_S[0] < t_us * 1e-6 < PLAUSIBLE_T_S[1]
        if length is None or not plausible or at + 8 + length > n:
            at += 1
            skipped += 1
            continue
        frame = data[at + 8 : at + 8 + length]
        name = _IDS.get(_msgid(data, at + 8))
        at += 8 + length
        if name is None:
            continue
        # A station on two links (or a router echoing) logs each frame twice, the copy up
        # to a second later: the same bytes, sequence number included, within seconds.
        t_s = t_us * 1e-6
        if t_s - seen.get(frame, -np.inf) < DUPLICATE_S:
            duplicates += 1
            continue
        seen[frame] = t_s
        try:
            msg = mav.decode(bytearray(frame))
        except (mavlink.MAVError, struct.error, ValueError, IndexError):
            skipped += length
            continue
        out.append((t_s, msg))
    return out, skipped, duplicates


def _vehicle_id(frames: list[tuple[float, object]]) -> tuple[int, int] | None:
    """The (system, component) of the vehicle: the most frequent HEARTBEAT source that
    names an autopilot and is no ground station or peripheral."""
    count: Counter[tuple[int, int]] = Counter()
    for _, msg in frames:
        if (
            msg.get_type() == "HEARTBEAT"
            and msg.autopilot != AUTOPILOT_INVALID
            and msg.type not in NOT_VEHICLES
        ):
            count[(msg.get_srcSystem(), msg.get_srcComponent())] += 1
    return count.most_common(1)[0][0] if count else None


def _own_time(msg: object) -> float | None:
    """The vehicle's own time [s] a message carries, or None."""
    for field, scale in (("time_boot_ms", 1e-3), ("time_usec", 1e-6)):
        value = getattr(msg, field, None)
        if value:
            return float(value) * scale
    return None


def read_tlog(path: str | os.PathLike, progress: Progress | None = None) -> FlightTable:
    """Read a MAVLink telemetry log into the flight table.

    Parameters
    ----------
    path : str or path
        The ``.tlog``, plain or gzip-compressed.
    progress : callable, optional
        ``progress(done, total)`` in bytes.

    Returns
    -------
    FlightTable
        ``kind = "mavlink-tlog"``; t = 0 at the vehicle's first message.

    Raises
    ------
    LogImportError
        For a file with no vehicle's messages in it.
    """
    with open_binary(path) as handle:
        data = handle.read()
    if progress is not None:
        progress(len(data), len(data))
    frames, skipped, duplicates = _frames(data)
    who = _vehicle_id(frames)
    if who is None:
        raise LogImportError(
            f"{path}: no vehicle's HEARTBEAT in the telemetry (only a ground station's, or no "
            "MAVLink frames at all)"
        )
    by_type: dict[str, list[tuple[float, object]]] = defaultdict(list)
    for t, msg in frames:
        if (msg.get_srcSystem(), msg.get_srcComponent()) == who:
            by_type[msg.get_type()].append((t, msg))
        elif msg.get_type() == "PARAM_VALUE" and msg.get_srcSystem() == who[0]:
            by_type["PARAM_VALUE"].append((t, msg))
    table = _to_table(str(path), by_type, who, skipped)
    if not duplicates:
        return table
    said = f"{duplicates} frames were logged twice, the same bytes within seconds: read once"
    return replace(table, warnings=(*table.warnings, said))


def _times(rows: list[tuple[float, object]], offset: float | None) -> np.ndarray:
    """Times [s] on the station's clock of ``rows``: the vehicle's own time plus ``offset``
    where a row has it, else its receive time."""
    out = []
    for t, msg in rows:
        own = _own_time(msg) if offset is not None else None
        out.append(t if own is None else own + offset)
    return np.array(out, float)


def _clock_offset(by_type: Mapping[str, list[tuple[float, object]]]) -> float | None:
    """Median of (receive time - the vehicle's own time) [s], or None when the vehicle's
    clock restarts in the log (a reboot) or no message carries it. The vehicle's clock is
    the one to differentiate: a station receives in bursts (UAVLogViewer's vtol.tlog
    has 4 Hz attitude arriving five at a time) and out of order."""
    gaps = []
    for name in ("ATTITUDE", "SERVO_OUTPUT_RAW", "LOCAL_POSITION_NED", "SCALED_IMU", "RAW_IMU"):
        rows = by_type.get(name, [])
        own = [(t, _own_time(m)) for t, m in rows]
        own = [(t, o) for t, o in own if o is not None]
        if len(own) < 10:
            continue
        o = np.array([b for _, b in own])
        # Frames come out of order by a second or two (a radio's retries, a station's
        # buffering); a clock minutes back is the vehicle's reboot.
        if np.any(np.diff(o) < -REBOOT_S):
            return None
        gaps.append(np.median(np.array([a for a, _ in own]) - o))
    return float(np.median(gaps)) if gaps else None


def _to_table(
    path: str, by_type: Mapping[str, list[tuple[float, object]]], who: tuple[int, int], skipped: int
) -> FlightTable:
    warnings: list[str] = []
    if skipped:
        warnings.append(f"{skipped} bytes of the telemetry were no MAVLink frame and skipped")
    offset = _clock_offset(by_type)
    if offset is None:
        warnings.append(
            "times are the ground station's receive times (the vehicle's own clock restarts or "
            "is absent): the link's jitter is in them"
        )
    params = {
        m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id.decode(): float(
            m.param_value
        )
        for _, m in by_type.get("PARAM_VALUE", [])
    }
    all_t = [_times(rows, offset) for name, rows in by_type.items() if name != "PARAM_VALUE"]
    t0 = float(min(t.min() for t in all_t if t.size))
    series: dict[str, Series] = {}

    def rows_of(name: str) -> tuple[np.ndarray, list[object]]:
        rows = by_type.get(name, [])
        return _times(rows, offset) - t0, [m for _, m in rows]

    def put(channel: str, name: str, values: np.ndarray, source: str, keep=None) -> None:
        t, _ = rows_of(name)
        if channel in series or not len(t):
            return
        keep = np.ones(len(t), bool) if keep is None else keep
        if keep.sum() >= 2:
            order = np.argsort(t[keep], kind="stable")
            series[channel] = Series(t[keep][order], values[keep][order], f"{name}.{source}")

    def fields(name: str, *names: str) -> np.ndarray:
        _, msgs = rows_of(name)
        return np.array([[float(getattr(m, f)) for f in names] for m in msgs], float).reshape(
            -1, len(names)
        )

    heartbeats = [m for _, m in by_type.get("HEARTBEAT", [])]
    mav_type = int(Counter(m.type for m in heartbeats).most_common(1)[0][0])
    type_words = mavlink.enums["MAV_TYPE"][mav_type].description.rstrip(".")
    not_multirotor = None
    motor_count, frame = None, None
    if mav_type in MULTIROTOR_TYPES:
        motor_count, frame = MULTIROTOR_TYPES[mav_type]
    else:
        lift = ""
        if params.get("Q_ENABLE", 0) > 0:
            lift = f" with lift motors (Q_ENABLE {params['Q_ENABLE']:g}: an ArduPlane QuadPlane)"
        not_multirotor = f"{type_words.lower()}{lift} (HEARTBEAT type {mav_type})"
    facts_from = [f"HEARTBEAT type {mav_type}: {type_words}"]
    if "SIMSTATE" in by_type:
        warnings.append(
            "the telemetry carries SIMSTATE (ArduPilot's simulator state): a "
            "software-in-the-loop simulation, not a hardware flight"
        )
    geometry = frame_geometry(params, motor_count) if not_multirotor is None else None
    if geometry is not None:
        facts_from.append(geometry.words)

    if "ATTITUDE" in by_type:
        e = fields("ATTITUDE", "roll", "pitch", "yaw")
        put("attitude_rad", "ATTITUDE", e, "roll,pitch,yaw")
        put("attitude_q", "ATTITUDE", euler_to_quat(e), "roll,pitch,yaw as a quaternion")
        rates = fields("ATTITUDE", "rollspeed", "pitchspeed", "yawspeed")
        put("rates_radps", "ATTITUDE", rates, "rollspeed,pitchspeed,yawspeed")
    for name, scale, words in (
        ("HIGHRES_IMU", 1.0, "xacc,yacc,zacc [m/s^2]"),
        ("SCALED_IMU", G_MPS2 / 1000, "xacc,yacc,zacc [mG] to m/s^2"),
        ("RAW_IMU", G_MPS2 / 1000, "xacc,yacc,zacc read as mG (ArduPilot sends them so)"),
    ):
        if name in by_type:
            put("accel_mps2", name, scale * fields(name, "xacc", "yacc", "zacc"), words)
    if "VIBRATION" in by_type:
        v = fields("VIBRATION", "vibration_x", "vibration_y", "vibration_z")
        put("vibration_mps2", "VIBRATION", v.max(axis=1), "vibration_x,y,z, the worst axis's")
        clip = fields("VIBRATION", "clipping_0", "clipping_1", "clipping_2").sum(axis=1)
        put("accel_clip", "VIBRATION", clip, "clipping_0+1+2")
    if "SCALED_PRESSURE" in by_type:
        p = fields("SCALED_PRESSURE", "press_abs")[:, 0]
        ok = p > 0
        if ok.any():
            # The standard atmosphere about the first reading: a barometer's own height.
            h = 44330.0 * (1.0 - (p / p[ok][0]) ** 0.190284)
            put("height_baro_m", "SCALED_PRESSURE", h, "press_abs [hPa] to height", ok)
    if "DISTANCE_SENSOR" in by_type:
        d = fields("DISTANCE_SENSOR", "current_distance", "min_distance", "max_distance")
        ok = (d[:, 0] >= d[:, 1]) & (d[:, 0] <= d[:, 2])
        put("height_range_m", "DISTANCE_SENSOR", d[:, 0] / 100, "current_distance [cm]", ok)
    if "LOCAL_POSITION_NED" in by_type:
        put(
            "position_ned_m",
            "LOCAL_POSITION_NED",
            fields("LOCAL_POSITION_NED", "x", "y", "z"),
            "x,y,z",
        )
        put(
            "velocity_ned_mps",
            "LOCAL_POSITION_NED",
            fields("LOCAL_POSITION_NED", "vx", "vy", "vz"),
            "vx,vy,vz",
        )
    if "VFR_HUD" in by_type:
        put(
            "collective_cmd",
            "VFR_HUD",
            fields("VFR_HUD", "throttle")[:, 0] / 100,
            "throttle [%] / 100",
        )
    if "SYS_STATUS" in by_type:
        vb = fields("SYS_STATUS", "voltage_battery", "current_battery")
        ok_v = (vb[:, 0] > 0) & (vb[:, 0] < 65535)
        put("battery_v", "SYS_STATUS", vb[:, 0] / 1000, "voltage_battery [mV] / 1000", ok_v)
        put("battery_a", "SYS_STATUS", vb[:, 1] / 100, "current_battery [cA] / 100", vb[:, 1] >= 0)
    if "BATTERY_STATUS" in by_type:
        _, msgs = rows_of("BATTERY_STATUS")
        # Unused cells read UINT16_MAX.
        volts = np.array([sum(c for c in m.voltages if c < 65535) / 1000 for m in msgs], float)
        put("battery_v", "BATTERY_STATUS", volts, "voltages [mV], the cells summed", volts > 0)
        amps = fields("BATTERY_STATUS", "current_battery")[:, 0]
        put("battery_a", "BATTERY_STATUS", amps / 100, "current_battery [cA] / 100", amps >= 0)
    if "SERVO_OUTPUT_RAW" in by_type and not_multirotor is None and motor_count:
        outputs, how = _motor_outputs(params, motor_count)
        lo, hi = params.get("MOT_PWM_MIN", 0.0), params.get("MOT_PWM_MAX", 0.0)
        pwm_words = "MOT_PWM_MIN..MOT_PWM_MAX"
        if not (lo > 0 and hi > lo):
            lo, hi, pwm_words = 1000.0, 2000.0, "assumed: the telemetry has no MOT_PWM_MIN/MAX"
        pwm = fields("SERVO_OUTPUT_RAW", *(f"servo{k}_raw" for k in outputs))
        put(
            "motor_cmd",
            "SERVO_OUTPUT_RAW",
            np.clip((pwm - lo) / (hi - lo), 0.0, 1.0),
            f"servo{outputs[0]}..{outputs[-1]}_raw ({how}) PWM {lo:g}..{hi:g} us ({pwm_words})",
        )
    t_hb, hbs = rows_of("HEARTBEAT")
    series["armed"] = Series(
        t_hb, np.array([bool(m.base_mode & ARMED_FLAG) for m in hbs]), "HEARTBEAT.base_mode armed"
    )
    if "EXTENDED_SYS_STATE" in by_type:
        landed = fields("EXTENDED_SYS_STATE", "landed_state")[:, 0]
        known = landed > 0
        put("landed", "EXTENDED_SYS_STATE", landed == 1, "landed_state 1 on ground", known)
    mode_raw = [mavutil.mode_string_v10(m) for m in hbs]
    mode_names = tuple(dict.fromkeys(mode_raw))
    series["mode"] = Series(
        t_hb, np.array([mode_names.index(v) for v in mode_raw]), "HEARTBEAT.custom_mode"
    )
    events = _events(t_hb, hbs, mode_raw)
    t_text, texts = rows_of("STATUSTEXT")
    events += [
        Event(float(t), f"STATUSTEXT {m.text.strip()}") for t, m in zip(t_text, texts, strict=True)
    ]
    vehicle = VehicleFacts(
        motor_count=motor_count,
        frame=frame if not_multirotor is None else type_words.lower(),
        not_multirotor=None if not_multirotor is None else f"a {not_multirotor}",
        command_top=params.get("MOT_SPIN_MAX"),
        motor_position_m=None if geometry is None else geometry.position_m,
        motor_spin=None if geometry is None else geometry.spin,
        facts_from=tuple(facts_from),
        parameters=params,
    )
    clock = "the vehicle's own clock on the station's" if offset is not None else "receive time"
    return FlightTable(
        path=path,
        kind="mavlink-tlog",
        series=series,
        vehicle=vehicle,
        time_origin=f"the vehicle's first message (system {who[0]}, component {who[1]}; {clock})",
        mode_names=mode_names,
        events=tuple(sorted(events, key=lambda e: e.t_s)),
        warnings=tuple(warnings),
    )


def _motor_outputs(params: Mapping[str, float], motor_count: int) -> tuple[list[int], str]:
    """The servo outputs (1-based) of motors 1..N: ArduPilot's SERVOn_FUNCTION 33.. where
    the telemetry has the parameters, else the first N outputs."""
    by_motor = {}
    for k in range(1, 17):
        function = int(params.get(f"SERVO{k}_FUNCTION", -1))
        if 33 <= function < 33 + motor_count:
            by_motor[function - 32] = k
    if len(by_motor) == motor_count:
        return [by_motor[i] for i in range(1, motor_count + 1)], "SERVOn_FUNCTION 33.."
    return list(
        range(1, motor_count + 1)
    ), "the first outputs, the telemetry has no SERVOn_FUNCTION"


def _events(t_s: np.ndarray, heartbeats: list[object], modes: list[str]) -> list[Event]:
    """Arming, disarming and mode changes, from the HEARTBEATs."""
    out: list[Event] = []
    armed, mode = None, None
    for t, m, name in zip(t_s, heartbeats, modes, strict=True):
        now = bool(m.base_mode & ARMED_FLAG)
        if now != armed:
            out.append(Event(float(t), "armed" if now else "disarmed"))
            armed = now
        if name != mode:
            out.append(Event(float(t), f"mode {name}"))
            mode = name
    return out
