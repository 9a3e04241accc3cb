"""The simulated vehicle stepped one control tick at a time, for live use.

:class:`SimulatedVehicle` runs the same kernels as :mod:`quadgs.simulator.batch` (plant, sensors,
firmware twin), driven purely through bytes like the real vehicle: :meth:`receive` takes
uplink bytes, :meth:`step` advances 20 ms and returns the downlink bytes the firmware sent in
that tick and the ground truth. It keeps no clock of its own: the caller (the live service,
a test) decides when a tick happens.

With the same seed and the same bytes received before the same ticks it flies exactly the
flight :func:`simulator.batch.simulate` flies (the noise is drawn from the same stream).

The boot comes first, in simulated time: at power-on the firmware prints its status line,
then calibrates (about 0.5 s for ``v2``, 65 s for ``thesis``) and sends nothing; bytes
received meanwhile wait for the first tick.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable

import numpy as np

from quadgs.protocol.downlink import FULL_FIELDS, format_basic, format_fields_header, format_full
from quadgs.protocol.firmwares import FirmwareName
from quadgs.simulator import firmware as fw
from quadgs.simulator.batch import SUBSTEPS, TRUTH_FIELDS, boot
from quadgs.simulator.effects import Effect, build_model, effect_tuple
from quadgs.simulator.params import NOMINAL, VehicleParams
from quadgs.simulator.plant import (
    SERVO_HISTORY,
    STATE_SIZE,
    X_POS,
    X_RATE,
    X_ROTOR,
    X_VEL,
    euler_angles,
    plant_tick,
)
from quadgs.simulator.sensors import ADC_SIZE, NOISE_SIZE, sample

#: Noise rows drawn at a time (the stream is the same however it is chunked).
NOISE_BLOCK = 1024
_I_Z, _I_W = FULL_FIELDS.index("z"), FULL_FIELDS.index("w")


class SimulatedVehicle:
    """The thesis vehicle with its firmware, one tick per :meth:`step`.

    Parameters
    ----------
    firmware : str
        ``"v2"`` or ``"thesis"``.
    effects : iterable of Effect
        Effects to inject.
    seed : int
        Noise seed.
    params : VehicleParams
        The vehicle.
    """

    def __init__(
        self,
        firmware: FirmwareName = "v2",
        effects: Iterable[Effect] = (),
        seed: int = 0,
        params: VehicleParams = NOMINAL,
    ) -> None:
        fw.firmware_kind(firmware)
        self.firmware = firmware
        self.effects = effect_tuple(effects)
        self.seed = int(seed)
        self.params = params
        self.period_s = params.firmware.period_s
        self._model = build_model(self.effects, params)
        self._x, self._state, self.boot_timeline = boot(firmware, params, self._model, seed)
        self._rng = np.random.default_rng(self.seed)
        self._noise = np.zeros((0, NOISE_SIZE))
        self._noise_at = 0
        self._pending = bytearray()
        self._hist = np.zeros((SERVO_HISTORY, 4), dtype=np.int64)
        self._target = np.zeros(4)
        self._work = np.zeros((5, STATE_SIZE))
        self._dx = np.zeros(STATE_SIZE)
        self._adc = np.zeros(ADC_SIZE, dtype=np.int64)
        self._servo = np.zeros(4, dtype=np.int64)
        self._tel = np.zeros(len(FULL_FIELDS))
        #: Ticks stepped since power-on (boot ticks included).
        self.steps = 0
        #: Firmware ticks run so far.
        self.ticks = 0
        self._boot_lines = [
            (t_s, text.encode("ascii") + b"\r\n") for t_s, text in self.boot_timeline.status_lines
        ]

    @property
    def t_s(self) -> float:
        """Simulated time since power-on of the next :meth:`step` [s]."""
        return self.steps * self.period_s

    @property
    def first_tick_s(self) -> float:
        """Power-on to the firmware's first tick [s]."""
        return self.boot_timeline.first_tick_s

    @property
    def firmware_state(self) -> fw.FirmwareState:
        """The firmware's state (for inspection with ``simulator.firmware``'s accessors)."""
        return self._state

    @property
    def servo_us(self) -> tuple[int, ...]:
        """The servo widths written by the last tick [us]."""
        return tuple(int(v) for v in self._servo)

    def receive(self, data: bytes) -> None:
        """Uplink bytes arriving now; the firmware's buffer gets them before the next tick."""
        self._pending += data

    def _next_noise(self) -> np.ndarray:
        if self._noise_at == self._noise.shape[0]:
            self._noise = self._rng.standard_normal((NOISE_BLOCK, NOISE_SIZE))
            self._noise_at = 0
        row = self._noise[self._noise_at]
        self._noise_at += 1
        return row

    def step(self) -> tuple[bytes, dict[str, float]]:
        """Advance one control period.

        Returns
        -------
        downlink : bytes
            What the firmware sent in this period (status line, ``#fields`` header, data
            line), possibly empty.
        truth : dict
            The plant at the tick's sampling instant: ``t`` [s since power-on], ``x``, ``y``,
            ``h`` [m], ``u``, ``v``, ``w`` [m/s], ``phi``, ``theta``, ``psi`` [rad], ``p``,
            ``q``, ``r`` [rad/s], ``omega1``..``omega4`` [rad/s].
        """
        t_s = self.t_s
        end_s = t_s + self.period_s
        out = bytearray()
        while self._boot_lines and self._boot_lines[0][0] < end_s:
            out += self._boot_lines.pop(0)[1]
        tick_s = self.first_tick_s + self.ticks * self.period_s
        if tick_s >= end_s - 1e-9:
            # Still booting: the plant rests, bytes wait for the first tick.
            self.steps += 1
            return bytes(out), self._truth(t_s)
        if self._pending:
            fw.firmware_receive(self._state, np.array(self._pending, dtype=np.uint8))
            self._pending.clear()
        k = self.ticks
        mag = sample(
            self._x,
            tick_s,
            self._target,
            self._model,
            True,
            self._next_noise(),
            self._adc,
            self._dx,
        )
        truth = self._truth(tick_s)
        t_ms = math.floor(tick_s * 1000.0 + 0.5)
        flags = fw.firmware_tick(self._state, t_ms, self._adc, mag, self._servo, self._tel)
        self._hist[k % SERVO_HISTORY] = self._servo
        plant_tick(
            self._x,
            k,
            self.first_tick_s,
            self.period_s,
            SUBSTEPS,
            self._hist,
            self._model,
            True,
            self._target,
            self._work,
        )
        self.ticks += 1
        self.steps += 1
        if flags & fw.FLAG_HEADER:
            out += format_fields_header(FULL_FIELDS)
        if flags & fw.FLAG_FULL:
            out += format_full(self._tel)
        if flags & fw.FLAG_BASIC:
            out += format_basic(self._tel[_I_Z], self._tel[_I_W])
        return bytes(out), truth

    def _truth(self, t_s: float) -> dict[str, float]:
        x = self._x
        phi, theta, psi = euler_angles(x)
        values = (
            x[X_POS],
            x[X_POS + 1],
            -x[X_POS + 2],
            x[X_VEL],
            x[X_VEL + 1],
            x[X_VEL + 2],
            phi,
            theta,
            psi,
            x[X_RATE],
            x[X_RATE + 1],
            x[X_RATE + 2],
            *(x[X_ROTOR + i] for i in range(4)),
        )
        record = {"t": float(t_s)}
        record.update(zip(TRUTH_FIELDS, (float(v) for v in values), strict=True))
        return record

    def info(self) -> dict[str, object]:
        """What the vehicle is: firmware, model name, effects and parameters (for ``info``)."""
        return {
            "firmware": self.firmware,
            "model": "quadgs nominal thesis quadrotor (MODEL.md)",
            "effects": [e.spec() for e in self.effects],
            "seed": self.seed,
            "parameters": _params_dict(self.params),
        }

    def close(self) -> None:
        """Nothing to release (the interface of ``simulator.avr.AvrVehicle``)."""

    def __enter__(self) -> SimulatedVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _params_dict(params: VehicleParams) -> dict[str, object]:
    return dataclasses.asdict(params)
