"""Whole flights in one compiled loop: :func:`simulate`, :func:`simulate_many`, :class:`SimResult`.

A flight, from power-on:

1. **Boot** (:func:`simulator.firmware.boot_timeline`): the vehicle stands on its feet, motors
   off; the firmware's offset calibration reads the sensors at rest (with the motors-off
   noise) at the boot's reading times; ``thesis`` takes about 65 s, ``v2`` 0.5 s. The ESC
   writes of the boot are all below the dead zones, so the plant stays at its exact rest
   equilibrium and is not integrated (a boot write that would turn a rotor is integrated;
   a vehicle whose rest is not level, with a ``com_offset``, first settles for 2 s).
2. **Ticks** every 20 ms from the boot's first tick: uplink bytes that have arrived by the
   tick go into the firmware's receive buffer (bytes finding it full are lost, as on the
   board); the sensors are sampled at the tick's instant; the firmware computes its servo
   widths and telemetry; the plant integrates the period with 20 RK4 steps of 1 ms, the
   command reaching the motors after the ``latency`` effect (0 nominally).

Command times are seconds since power-on (:mod:`quadgs.simulator.commands`). Unless
``profile=None``, a ``v2`` flight gets a telemetry-profile packet at t = 0 (full by default),
as ``quadgs simulate`` sends; the thesis firmware only has the basic line.

Noise comes from ``numpy.random.default_rng(seed)``, drawn before the compiled loop: the
same seed gives the same flight, bit for bit, and :func:`simulate_many` flies every variant
with the same draws (common random numbers: differences between variants are the
parameters', not the noise's).
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from quadgs.errors import QuadgsError
from quadgs.protocol.downlink import FIELD_DECIMALS, FULL_FIELDS
from quadgs.protocol.firmwares import FirmwareName, capabilities
from quadgs.protocol.recording import TRUTH_PREFIX, RecordingWriter
from quadgs.protocol.uplink import PROFILE_BASIC, PROFILE_FULL, Var
from quadgs.simulator import firmware as fw
from quadgs.simulator.commands import Command, CommandsLike, as_commands, uplink_stream
from quadgs.simulator.effects import Effect, build_model, calibration_model, effect_tuple
from quadgs.simulator.params import NOMINAL, VehicleParams
from quadgs.simulator.plant import (
    M_LATENCY,
    PHYSICS_DT_S,
    SERVO_HISTORY,
    STATE_SIZE,
    X_POS,
    X_QUAT,
    X_RATE,
    X_ROTOR,
    X_VEL,
    derivative,
    plant_tick,
    rest_state,
    rk4_step,
    rotor_target,
)
from quadgs.simulator.sensors import ADC_SIZE, NOISE_SIZE, sample, sample_at_rest, standard_noise

#: Physics steps per control tick: 1 kHz at the 50 Hz tick.
SUBSTEPS = 20
#: Names of the truth signals, in the order of :attr:`SimResult.truth` (PROTOCOL.md's truth
#: topic): position north, east [m], height [m], body velocity [m/s], Euler angles [rad],
#: body rates [rad/s], rotor speeds [rad/s].
TRUTH_FIELDS: tuple[str, ...] = (
    "x",
    "y",
    "h",
    "u",
    "v",
    "w",
    "phi",
    "theta",
    "psi",
    "p",
    "q",
    "r",
    "omega1",
    "omega2",
    "omega3",
    "omega4",
)
PROFILES = ("full", "basic")
#: Ticks flown per compiled call when a progress callback wants to hear (10 min of flight).
PROGRESS_CHUNK_TICKS = 30_000
_I_Z, _I_W = FULL_FIELDS.index("z"), FULL_FIELDS.index("w")
#: lroundf's 32-bit long on the AVR, and Print::printFloat's "ovf" limit, as protocol.downlink
#: prints them (tests/test_sim_batch.py holds the two to the same bytes).
LONG_LIMIT = 2.0**31
ARDUINO_OVF = 4294967040.0


class SimulationError(QuadgsError, ValueError):
    """A simulation request that cannot be flown (bad duration, firmware or profile)."""


@njit(cache=True, nogil=True)
def _fly(
    x: np.ndarray,
    model: np.ndarray,
    state: fw.FirmwareState,
    t0_s: float,
    period_s: float,
    noise: np.ndarray,
    up_data: np.ndarray,
    up_tick: np.ndarray,
    servo_hist: np.ndarray,
    tel_out: np.ndarray,
    flags_out: np.ndarray,
    servo_out: np.ndarray,
    truth_out: np.ndarray,
    k_start: int,
    k_end: int,
    cursor: np.ndarray,
) -> None:
    # Ticks k_start..k_end-1; cursor[0] is the next packet to deliver, so a flight can be
    # flown in pieces (for a progress bar) with the same result as in one piece.
    n_ticks = tel_out.shape[0]
    want_truth = truth_out.shape[0] == n_ticks
    target = np.zeros(4)
    work = np.zeros((5, x.shape[0]))
    dx = np.zeros(x.shape[0])
    adc = np.zeros(ADC_SIZE, dtype=np.int64)
    servo = np.zeros(4, dtype=np.int64)
    n_packets = up_tick.shape[0]
    pk = cursor[0]
    for k in range(k_start, k_end):
        while pk < n_packets and up_tick[pk] <= k:
            fw.firmware_receive(state, up_data[3 * pk : 3 * pk + 3])
            pk += 1
        t_s = t0_s + k * period_s
        mag = sample(x, t_s, target, model, True, noise[k], adc, dx)
        if want_truth:
            truth_out[k, :] = x
        t_ms = np.int64(math.floor(t_s * 1000.0 + 0.5))
        flags_out[k] = fw.firmware_tick(state, t_ms, adc, mag, servo, tel_out[k])
        for i in range(4):
            servo_hist[k % SERVO_HISTORY, i] = servo[i]
            servo_out[k, i] = servo[i]
        plant_tick(x, k, t0_s, period_s, SUBSTEPS, servo_hist, model, True, target, work)
    cursor[0] = pk


def boot(
    kind: str, params: VehicleParams, model: np.ndarray, seed: int, heading_deg: float = 0.0
) -> tuple[np.ndarray, fw.FirmwareState, fw.BootTimeline]:
    """Power-on to the first tick: the calibrated firmware and the plant at that tick.

    Parameters
    ----------
    kind : str
        Firmware, ``"thesis"`` or ``"v2"``.
    params : VehicleParams
        The vehicle.
    model : numpy.ndarray
        Its model vector (with effects).
    seed : int
        Noise seed (the boot's readings use their own stream derived from it).
    heading_deg : float
        Yaw [deg] the vehicle is set down at (0: north).

    Returns
    -------
    x : numpy.ndarray
        Plant state at the first tick.
    state : FirmwareState
        The firmware after its offset calibration.
    timeline : BootTimeline
        The firmware's boot.
    """
    timeline = fw.boot_timeline(kind, params)
    x = rest_state(params, model, heading_deg)
    _settle(x, model)
    state = fw.new_firmware_state(kind, params)
    n = timeline.calibration_readings
    # A stream apart from the flight's, so the flight's noise does not depend on the boot.
    noise = np.random.default_rng([seed, 1]).standard_normal((n, NOISE_SIZE))
    adc = np.zeros((n, ADC_SIZE), dtype=np.int64)
    mag = np.zeros(n, dtype=np.int64)
    sample_at_rest(
        x,
        timeline.calibration_start_s,
        timeline.reading_period_s,
        calibration_model(model),
        noise,
        adc,
        mag,
    )
    fw.firmware_calibrate(state, adc, mag)
    _integrate_boot_writes(x, model, timeline)
    return x, state, timeline


#: Longest a vehicle is let settle onto its feet before the boot's readings [s].
SETTLE_S = 2.0


def _settle(x: np.ndarray, model: np.ndarray) -> None:
    # The level rest state is an exact equilibrium unless an effect (a centre-of-mass
    # offset) loads the feet unequally: then let the craft settle onto its tilt first.
    dx = np.zeros(STATE_SIZE)
    target = np.zeros(4)
    derivative(x, 0.0, target, model, True, dx)
    if np.abs(dx).max() < 1e-9:
        return
    work = np.zeros((5, STATE_SIZE))
    for s in range(round(SETTLE_S / PHYSICS_DT_S)):
        rk4_step(x, s * PHYSICS_DT_S, PHYSICS_DT_S, target, model, True, work)


def _integrate_boot_writes(x: np.ndarray, model: np.ndarray, timeline: fw.BootTimeline) -> None:
    # The boot's ESC writes are below every dead zone: the rest state is an equilibrium and
    # stays exact. Only a write that turns a rotor needs the plant integrated.
    target = np.zeros(4)
    work = np.zeros((5, STATE_SIZE))
    writes = [w for w in timeline.servo_writes if w[0] < timeline.first_tick_s]
    for j, (t_s, widths) in enumerate(writes):
        rotor_target(np.array(widths, dtype=np.int64), model, target)
        if not target.any() and not x[X_ROTOR : X_ROTOR + 4].any():
            continue
        end_s = writes[j + 1][0] if j + 1 < len(writes) else timeline.first_tick_s
        steps = round((end_s - t_s) / PHYSICS_DT_S)
        for s in range(steps):
            rk4_step(x, t_s + s * PHYSICS_DT_S, PHYSICS_DT_S, target, model, True, work)


@dataclass(frozen=True)
class Variant:
    """One parameter variant for :func:`simulate_many`: a vehicle and its effects."""

    effects: tuple[Effect, ...] = ()
    params: VehicleParams = NOMINAL


@dataclass(frozen=True, eq=False)
class SimResult:
    """A simulated flight, tick by tick.

    Attributes
    ----------
    firmware : str
        ``"thesis"`` or ``"v2"``.
    effects : tuple of Effect
        The effects injected.
    seed : int
        The noise seed.
    params : VehicleParams
        The vehicle.
    duration_s : float
        Flight length asked for, from power-on [s].
    boot_s : float
        Power-on to the first tick [s].
    t_s : numpy.ndarray
        ``float64[n]``: each tick's time since power-on [s].
    flags : numpy.ndarray
        ``int64[n]``: the firmware's line flags per tick (``simulator.firmware.FLAG_*``).
    telemetry_raw : numpy.ndarray
        ``float64[n, 21]``: the firmware's full-profile values per tick, unrounded.
    servo_us : numpy.ndarray
        ``int64[n, 4]``: the servo widths written per tick [us].
    state : numpy.ndarray or None
        ``float64[n, STATE_SIZE]``: the plant's state at each tick (``truth=True``).
    started : str
        ISO 8601 time the simulation ran (UTC).
    heading_deg : float
        Yaw the vehicle was set down at [deg] (0: north).
    """

    firmware: FirmwareName
    effects: tuple[Effect, ...]
    seed: int
    params: VehicleParams
    duration_s: float
    boot_s: float
    t_s: np.ndarray
    flags: np.ndarray
    telemetry_raw: np.ndarray
    servo_us: np.ndarray
    state: np.ndarray | None
    started: str
    heading_deg: float = 0.0
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def sent_full(self) -> np.ndarray:
        """``bool[n]``: the ticks that sent a full-profile line."""
        return (self.flags & fw.FLAG_FULL) != 0

    @property
    def sent_basic(self) -> np.ndarray:
        """``bool[n]``: the ticks that sent a basic line."""
        return (self.flags & fw.FLAG_BASIC) != 0

    @property
    def profile(self) -> str:
        """``"full"`` if any tick sent a full line, else ``"basic"``."""
        return "full" if self.sent_full.any() else "basic"

    @property
    def telemetry(self) -> dict[str, np.ndarray]:
        """The 21 fields as the station logs them, per tick (``float64[n]`` each).

        A full line's values are rounded as the firmware prints them (``FIELD_DECIMALS``);
        a basic line carries ``z`` and ``w`` printed as ``Print::printFloat(x, 2)`` prints
        them; ``t_ms`` is the tick's millis(). NaN where the tick sent nothing for a field.
        """
        if "telemetry" not in self._cache:
            self._cache["telemetry"] = _logged(self.telemetry_raw, self.flags)
        return self._cache["telemetry"]

    @property
    def truth(self) -> dict[str, np.ndarray]:
        """Ground truth per tick by :data:`TRUTH_FIELDS` name; needs ``truth=True``."""
        if self.state is None:
            raise SimulationError("this flight was simulated without truth=True")
        if "truth" not in self._cache:
            self._cache["truth"] = truth_signals(self.state)
        return self._cache["truth"]

    def meta(self) -> dict[str, object]:
        """The recording's comment lines (RECORDING.md)."""
        return {
            "source": "sim",
            "vehicle": "sim",
            "firmware": self.firmware,
            "profile": self.profile,
            "effects": " ".join(e.spec() for e in self.effects) or "none",
            "seed": self.seed,
            "duration_s": self.duration_s,
            "boot_s": self.boot_s,
            "started": self.started,
            # Only when set, so a north start writes the same file as before the option.
            **({"heading_deg": self.heading_deg} if self.heading_deg else {}),
        }

    def write_recording(self, path: str | os.PathLike[str]) -> int:
        """Write the flight as a quadrec/1 recording, the rows the station would have logged.

        The full profile's columns (or ``t_ms, z, w`` for a basic-only flight), one row per
        tick whose line the station would have accepted; with truth, the ``true_`` columns of
        :data:`TRUTH_FIELDS`.
        Rows of basic lines in a full recording have NaN in the fields they lack.

        Returns
        -------
        int
            Rows written.
        """
        tel = self.telemetry
        columns = list(FULL_FIELDS) if self.profile == "full" else ["t_ms", "z", "w"]
        # The ticks whose line the station accepted.
        rows = np.flatnonzero(np.isfinite(tel["t_ms"]))
        table = [tel[c][rows] for c in columns]
        ints = [FIELD_DECIMALS.get(c, 1) == 0 for c in columns]
        if self.state is not None:
            truth = self.truth
            columns += [TRUTH_PREFIX + name for name in TRUTH_FIELDS]
            table += [truth[name][rows] for name in TRUTH_FIELDS]
            ints += [False] * len(TRUTH_FIELDS)
        with RecordingWriter(path, self.meta(), columns) as writer:
            for j in range(rows.size):
                writer.write_row(
                    [
                        int(col[j]) if is_int and math.isfinite(col[j]) else float(col[j])
                        for col, is_int in zip(table, ints, strict=True)
                    ]
                )
        return int(rows.size)


def truth_signals(state: np.ndarray) -> dict[str, np.ndarray]:
    """Truth signals (:data:`TRUTH_FIELDS`) of plant states ``float64[n, STATE_SIZE]``."""
    qw, qx, qy, qz = (state[:, X_QUAT + k] for k in range(4))
    n = qw * qw + qx * qx + qy * qy + qz * qz
    phi = np.arctan2(2.0 * (qw * qx + qy * qz), n - 2.0 * (qx * qx + qy * qy))
    theta = np.arcsin(np.clip(2.0 * (qw * qy - qz * qx) / n, -1.0, 1.0))
    psi = np.arctan2(2.0 * (qw * qz + qx * qy), n - 2.0 * (qy * qy + qz * qz))
    values = [
        state[:, X_POS],
        state[:, X_POS + 1],
        -state[:, X_POS + 2],
        state[:, X_VEL],
        state[:, X_VEL + 1],
        state[:, X_VEL + 2],
        phi,
        theta,
        psi,
        state[:, X_RATE],
        state[:, X_RATE + 1],
        state[:, X_RATE + 2],
        *(state[:, X_ROTOR + k] for k in range(4)),
    ]
    return dict(zip(TRUTH_FIELDS, values, strict=True))


def _round_half_away(x: np.ndarray) -> np.ndarray:
    return np.copysign(np.floor(np.abs(x) + 0.5), x)


def round_full(values: np.ndarray, decimals: int) -> np.ndarray:
    """Values as a full line prints and the station parses them (``format_value``, vectorised).

    ``decimals > 0``: ``n = round_half_away(float32(x) * float32(10^d))``, value ``n / 10^d``
    (IEEE division is correctly rounded, so it equals parsing the printed decimal). A value
    the firmware cannot print (beyond a 32-bit long once scaled, or not finite) is NaN: the
    line carries ``nan`` there and the station rejects it.
    """
    values = np.asarray(values, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        if decimals == 0:
            scaled = values
        else:
            scaled = (values.astype(np.float32) * np.float32(10**decimals)).astype(np.float64)
        printable = np.isfinite(scaled) & (np.abs(scaled) < LONG_LIMIT)
        printable &= np.abs(values) * 10**decimals < 2 * LONG_LIMIT
        n = np.where(printable, _round_half_away(np.where(printable, scaled, 0.0)), np.nan)
    return n if decimals == 0 else n / 10**decimals


def round_basic(values: np.ndarray) -> np.ndarray:
    """Values as ``Print::printFloat(x, 2)`` prints them on the AVR (float32), parsed back."""
    with np.errstate(over="ignore", invalid="ignore"):
        v = np.asarray(values, dtype=np.float64).astype(np.float32)
    # Print::printFloat writes nan, inf or ovf here: the station rejects the line.
    printable = np.isfinite(v) & (np.abs(v) <= np.float32(ARDUINO_OVF))
    v = np.where(printable, v, np.float32(0.0))
    negative = v < 0
    number = np.abs(v)
    rounding = np.float32(0.5) / np.float32(10.0) / np.float32(10.0)
    number = number + rounding
    whole = np.floor(number)
    rem = number - whole
    hundredths = whole.astype(np.float64) * 100.0
    for weight in (10.0, 1.0):
        rem = rem * np.float32(10.0)
        digit = np.floor(rem)
        hundredths += digit.astype(np.float64) * weight
        rem = rem - digit
    # The printed text "w.dd" parses to the nearest double of that decimal: n / 100.
    out = hundredths / 100.0
    return np.where(printable, np.where(negative, -out, out), np.nan)


def _logged(raw: np.ndarray, flags: np.ndarray) -> dict[str, np.ndarray]:
    full = (flags & fw.FLAG_FULL) != 0
    basic = (flags & fw.FLAG_BASIC) != 0
    table = np.full(raw.shape, np.nan)
    for j, name in enumerate(FULL_FIELDS):
        table[full, j] = round_full(raw[full, j], FIELD_DECIMALS[name])
    table[basic, _I_Z] = round_basic(raw[basic, _I_Z])
    table[basic, _I_W] = round_basic(raw[basic, _I_W])
    table[basic, 0] = raw[basic, 0]
    # A line with a field the firmware printed as nan fails the station's parser: the
    # station logs nothing for that tick.
    rejected = (full & np.isnan(table).any(axis=1)) | (
        basic & np.isnan(table[:, [_I_Z, _I_W]]).any(axis=1)
    )
    table[rejected] = np.nan
    return {name: table[:, j] for j, name in enumerate(FULL_FIELDS)}


def _prepare(
    commands: CommandsLike, firmware: FirmwareName, profile: str | None
) -> tuple[Command, ...]:
    fw.firmware_kind(firmware)
    cmds = as_commands(commands)
    if profile is not None:
        if profile not in PROFILES:
            raise SimulationError(f"unknown profile {profile!r}: expected full or basic")
        if capabilities(firmware).telemetry_settable:
            value = PROFILE_FULL if profile == "full" else PROFILE_BASIC
            cmds = (Command(0.0, int(Var.PROFILE), value), *cmds)
    return cmds


def _run_one(
    cmds: Sequence[Command],
    duration_s: float,
    firmware: FirmwareName,
    effects: tuple[Effect, ...],
    seed: int,
    params: VehicleParams,
    truth: bool,
    noise_cache: dict[int, np.ndarray],
    progress: Callable[[int], object] | None = None,
    heading_deg: float = 0.0,
) -> SimResult:
    model = build_model(effects, params)
    x, state, timeline = boot(firmware, params, model, seed, heading_deg)
    period_s = params.firmware.period_s
    t0 = timeline.first_tick_s
    n_ticks = _ticks(duration_s, t0, period_s)
    if n_ticks not in noise_cache:
        noise_cache[n_ticks] = standard_noise(seed, n_ticks)
    noise = noise_cache[n_ticks]
    data, t_cmd = uplink_stream(cmds)
    # Packet k is in the buffer at the first tick at or after its arrival.
    up_tick = np.maximum(np.ceil((t_cmd - t0) / period_s - 1e-9), 0).astype(np.int64)
    tel = np.zeros((n_ticks, len(FULL_FIELDS)))
    flags = np.zeros(n_ticks, dtype=np.int64)
    servo = np.zeros((n_ticks, 4), dtype=np.int64)
    states = np.zeros((n_ticks if truth else 0, STATE_SIZE))
    hist = np.zeros((SERVO_HISTORY, 4), dtype=np.int64)
    if model[M_LATENCY] >= SERVO_HISTORY * period_s:
        raise SimulationError("latency longer than the servo history")
    cursor = np.zeros(1, dtype=np.int64)
    chunk = max(1, n_ticks if progress is None else PROGRESS_CHUNK_TICKS)
    for k0 in range(0, n_ticks, chunk):
        k1 = min(n_ticks, k0 + chunk)
        _fly(
            x,
            model,
            state,
            t0,
            period_s,
            noise,
            data,
            up_tick,
            hist,
            tel,
            flags,
            servo,
            states,
            k0,
            k1,
            cursor,
        )
        if progress is not None:
            progress(k1 - k0)
    return SimResult(
        firmware=firmware,
        effects=effects,
        seed=seed,
        params=params,
        duration_s=float(duration_s),
        boot_s=t0,
        t_s=t0 + np.arange(n_ticks) * period_s,
        flags=flags,
        telemetry_raw=tel,
        servo_us=servo,
        state=states if truth else None,
        started=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        heading_deg=heading_deg,
    )


def _check_duration(duration_s: float) -> float:
    d = float(duration_s)
    if not math.isfinite(d) or d <= 0:
        raise SimulationError(f"duration must be a positive number of seconds, got {duration_s}")
    return d


def simulate(
    commands: CommandsLike,
    duration_s: float,
    firmware: FirmwareName = "v2",
    effects: Iterable[Effect] = (),
    seed: int = 0,
    params: VehicleParams = NOMINAL,
    truth: bool = False,
    profile: str | None = "full",
    progress: Callable[[int], object] | None = None,
    heading_deg: float = 0.0,
) -> SimResult:
    """Fly a command script from power-on for ``duration_s`` seconds.

    Parameters
    ----------
    commands : path, sequence of Command or of (t_s, var, value)
        Uplink packets, times since power-on [s].
    duration_s : float
        Flight length from power-on [s] (the boot is part of it).
    firmware : str
        ``"v2"`` or ``"thesis"``.
    effects : iterable of Effect
        Parsed effects to inject (``quadgs.effects.parse_effects(["ground_effect:k=2.0"])``).
    seed : int
        Noise seed.
    params : VehicleParams
        The vehicle.
    truth : bool
        Keep the plant's state per tick (:attr:`SimResult.truth`).
    profile : str or None
        ``"full"`` or ``"basic"``: a v2 flight is sent this telemetry profile at t = 0;
        ``None`` leaves it to the commands (v2 boots basic).
    progress : callable, optional
        Called with the number of ticks flown after each piece of the flight (e.g. a tqdm
        bar's ``update``); :func:`tick_count` gives the total.
    heading_deg : float
        Yaw psi [deg] the vehicle is set down at; 0 (north, the default) is MODEL.md's zero
        state. The v2 firmware's LQR turns it to its estimated north at take-off.

    Returns
    -------
    SimResult
    """
    duration_s = _check_duration(duration_s)
    heading = float(heading_deg)
    if not math.isfinite(heading):
        raise SimulationError(f"heading must be a finite number of degrees, got {heading_deg}")
    cmds = _prepare(commands, firmware, profile)
    return _run_one(
        cmds,
        duration_s,
        firmware,
        effect_tuple(effects),
        int(seed),
        params,
        truth,
        {},
        progress,
        heading,
    )


def tick_count(
    duration_s: float, firmware: FirmwareName = "v2", params: VehicleParams = NOMINAL
) -> int:
    """Firmware ticks in a flight of ``duration_s`` seconds from power-on."""
    t0 = fw.boot_timeline(firmware, params).first_tick_s
    return _ticks(duration_s, t0, params.firmware.period_s)


def _ticks(duration_s: float, t0_s: float, period_s: float) -> int:
    return max(0, math.ceil((duration_s - t0_s) / period_s - 1e-9))


def simulate_many(
    commands: CommandsLike,
    duration_s: float,
    variants: Sequence[Variant | Iterable[Effect] | VehicleParams],
    firmware: FirmwareName = "v2",
    seed: int = 0,
    truth: bool = False,
    profile: str | None = "full",
    workers: int = 1,
) -> list[SimResult]:
    """Fly the same commands with several vehicle variants (same seed: same noise draws).

    Parameters
    ----------
    commands, duration_s, firmware, seed, truth, profile
        As for :func:`simulate`.
    variants : sequence
        Each a :class:`Variant`, a :class:`VehicleParams` (no effects) or an iterable of
        parsed effects (nominal vehicle).
    workers : int
        Threads flying variants at once (the compiled loop releases the GIL).

    Returns
    -------
    list of SimResult
        In the order of ``variants``.
    """
    duration_s = _check_duration(duration_s)
    cmds = _prepare(commands, firmware, profile)
    runs = []
    for v in variants:
        if isinstance(v, Variant):
            runs.append((effect_tuple(v.effects), v.params))
        elif isinstance(v, VehicleParams):
            runs.append(((), v))
        elif isinstance(v, Mapping):
            raise SimulationError("a variant is a Variant, VehicleParams or effects")
        else:
            runs.append((effect_tuple(v), NOMINAL))
    cache: dict[int, np.ndarray] = {}

    def one(run: tuple[tuple[Effect, ...], VehicleParams]) -> SimResult:
        return _run_one(cmds, duration_s, firmware, run[0], int(seed), run[1], truth, cache)

    if workers <= 1 or len(runs) <= 1:
        return [one(r) for r in runs]
    # The first flight compiles the kernels and fills the noise cache the threads share.
    first = one(runs[0])
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return [first, *pool.map(one, runs[1:])]
