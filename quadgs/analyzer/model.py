"""The nominal model as equation error: the recorded PWM replayed through the actuator chain.

The recorded servo widths drive the stable part of the model (saturation, dead zone, static
curve, first-order lag; MODEL.md 5.2, 5.3) on a 1 ms grid, and the rigid-body equations turn
the rotor speeds into a predicted vertical acceleration and angular accelerations. Those are
integrated (once for the gyro, twice for the height) and compared with the sensors in level
form with a free start value per short segment: nothing is fed back, so nothing diverges, and
white sensor noise stays white (a differenced gyro would make it a non-invertible MA(1)).

Every regressor at sample k uses inputs up to the tick before k only: the PWM written at
tick k acts from t_k on, and the range, gyro and compass samples at k are compared with
integrals up to t_k. The z accelerometer and compass channels use the EKF's prior attitude
(the estimate before it saw the sample), so sensor noise never leaks into its own
regressor through the estimator.

The x and y accelerometers are compared with the tilt integrated from the gyros
(:meth:`Basis.tilt_reference`), not with the EKF's attitude: the EKF is built from those
accelerometers, so an accelerometer that does not read gravity (specific force, drag)
fools it, and its error would be shared by the residual and the candidate's column. The
gyro integral is exact over short spans and drifts as a random walk; that drift is the
channel's level, removed by a causal local-level Kalman filter (:attr:`Channel.level_ratio`):
a two-sided nuisance (a per-segment mean) would mix the accelerometer noise that the closed
loop feeds back into later tilt into earlier regressors and bias every tilt fit.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter
from scipy.signal import butter, filtfilt, lfilter

from quadgs.analyzer.flight import (
    RANGE_HOLD_FROM_M,
    REST_BELOW_M,
    Flight,
    rest_range_reading_m,
    runs,
)
from quadgs.simulator.params import NOMINAL, VehicleParams

GRID_S = 0.001  # the replay grid [s]: the simulator's own plant step and latency resolution
#: Longest segment [s] with one free start value (gyro) or start value and rate (height).
SEGMENT_S = {
    "z": 2.0,
    "p": 2.0,
    "q": 2.0,
    "r": 2.0,
    "heading": 4.0,
    "heading_turn": 60.0,
    "ax": 1e9,
    "ay": 1e9,
}
#: Time constant [s] of the causal low-pass that pulls the gyro-integrated tilt towards the
#: EKF's prior: it keeps a drifting gyro's integral near the true level, it is slow enough
#: that the EKF's accelerometer noise hardly reaches the x and y accelerometer channels, and
#: a gyro drift's lag behind it (this time constant times the bias) is what those channels
#: see of the drift.
TILT_LEVEL_S = 6.0
#: Window [s] of the running median taken as the gyros' slow offset: longer than a doublet
#: or the take-off turn, short against a drifting bias's change.
GYRO_LEVEL_S = 8.0
#: A tilt [deg] beyond any controlled flight here (doublets and the controller's own
#: excursions stay under about 20 deg): the vehicle is tumbling or has a foot on the floor.
LOST_CONTROL_DEG = 30.0
#: Time [s] before the first such tilt from which the stretch is left out (the divergence
#: that leads to it).
LOST_CONTROL_LEAD_S = 1.0
#: Time [s] under that tilt after which a vehicle that went over it is back under control
#: (a doublet or a gust recovered from: several closed-loop time constants).
LOST_CONTROL_RECOVERY_S = 3.0
#: Time [s] after the motors stop before the craft counts as at rest.
SETTLE_AFTER_STOP_S = 2.0
#: Specific force [m/s^2] at rest off its calibrated value by more than the largest
#: accelerometer bias the effect allows (2 m/s^2 per axis, docs/effects.md): the craft is
#: not standing level and still. It slides on the floor (friction reads up to 0.6 g), lies
#: tilted (more than about 12 deg) or upside down, and its rest reads that force, not a
#: calibration error.
LEVEL_REST_MAX_MPS2 = 2.0
#: Shortest segment [s] kept.
MIN_SEGMENT_S = 0.3
#: The take-off window [s] around the first airborne sample: the rest before it and the
#: first seconds of flight, in which the v2 LQR (a gain on the absolute yaw estimate) turns
#: a vehicle set down away from its estimated north; the gyro's random walk in flight
#: (about 0.06 deg per tick) keeps the flight part short.
TAKE_OFF_WINDOW_S = (-10.0, 4.0)
#: Mean loss [deg] of the firmware's whole-degree heading, ``int(magReading / 10)`` of
#: tenths that the compass noise spreads evenly (MODEL.md, A.4).
HEADING_TRUNCATION_DEG = 0.45


#: The telemetry prints the height in millimetres (PROTOCOL.md's three decimals).
RANGE_PRINT_STEP_M = 0.001


@dataclass
class Channel:
    """One measured channel in level form.

    ``y`` is the measurement minus the nominal prediction at the channel's samples; ``seg``
    numbers the segments that each get free nuisance terms (polynomial of degree ``order`` in
    time; -1 for none); ``w`` are relative weights (inverse noise scale).
    """

    name: str
    unit: str
    rows: np.ndarray
    t_s: np.ndarray
    y: np.ndarray
    w: np.ndarray
    seg: np.ndarray
    order: int
    #: Smallest noise scale [unit] to assume (the quantisation step over sqrt 12).
    sigma_floor: float = 0.0
    #: Cross-validate on blocks of this channel's own span, not the flight's time blocks
    #: (a channel confined to one short window would otherwise sit in a single block).
    own_cv_blocks: bool = False
    #: Estimate an AR(2) prewhitening filter from the nominal residual (a short window's
    #: residual is mostly the structure sought, which the filter would whiten away).
    whiten: bool = True
    #: When positive, the nuisance is a random-walk level per segment instead of the
    #: polynomial, removed by a causal Kalman filter: the ratio of the level's step variance
    #: to the white noise variance.
    level_ratio: float = 0.0

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.rows)


@dataclass
class Replay:
    """Rotor speeds and thrusts on the replay grid.

    Attributes
    ----------
    omega_radps : numpy.ndarray
        ``(G, 4)`` rotor speed at each grid instant [rad/s].
    thrust_N : numpy.ndarray
        ``(G, 4)`` mean thrust over each grid step [N].
    """

    omega_radps: np.ndarray
    thrust_N: np.ndarray


def compass_reading_deg(
    phi: np.ndarray, theta: np.ndarray, psi: np.ndarray, incl_rad: float
) -> np.ndarray:
    """The 2-axis compass reading [deg] (``-psi`` when level) of a field dipping by
    ``incl_rad``, at roll, pitch and yaw [rad]."""
    bx_n, bz_n = np.cos(incl_rad), np.sin(incl_rad)
    # R^T b with R = Rz(psi) Ry(theta) Rx(phi), body to NED.
    v1, v2, v3 = np.cos(psi) * bx_n, -np.sin(psi) * bx_n, bz_n
    w1 = np.cos(theta) * v1 - np.sin(theta) * v3
    w2 = v2
    w3 = np.sin(theta) * v1 + np.cos(theta) * v3
    by = np.cos(phi) * w2 + np.sin(phi) * w3
    return np.degrees(np.arctan2(by, w1))


def sliding_level(
    ax_mps2: np.ndarray, ay_mps2: np.ndarray, az_mps2: np.ndarray, level_az_mps2: float
) -> bool:
    """Whether accelerometer readings at rest are a craft sliding on a level floor.

    A sliding craft reads the floor's friction horizontally and still the level rest on z
    (the floor's normal force is its weight). A craft lying tilted reads the same magnitude
    as at level rest, its z short by the horizontal part it gained. The readings are a slide
    when z lies within the largest allowed bias of the level rest and above what the tilt
    that gives their horizontal part leaves on z by more than that bias, so that no tilt
    with an allowed bias reads them.

    Parameters
    ----------
    ax_mps2, ay_mps2, az_mps2 : numpy.ndarray
        The accelerometer readings at rest [m/s^2].
    level_az_mps2 : float
        The calibrated z reading of a craft standing level [m/s^2].

    Returns
    -------
    bool
        True when the z readings are still a calibration of the z accelerometer.
    """
    horizontal_mps2 = float(np.median(np.hypot(ax_mps2, ay_mps2)))
    dz_mps2 = float(np.median(az_mps2)) - level_az_mps2
    tilted_dz_mps2 = np.sqrt(max(level_az_mps2**2 - horizontal_mps2**2, 0.0)) - level_az_mps2
    return abs(dz_mps2) <= LEVEL_REST_MAX_MPS2 and dz_mps2 - tilted_dz_mps2 > LEVEL_REST_MAX_MPS2


def first_order_lowpass(x: np.ndarray, pole: float) -> np.ndarray:
    """``x`` through the causal first-order low-pass ``y[k] = pole y[k-1] + (1 - pole) x[k]``,
    settled at ``x[0]``; ``pole`` is exp(-step / time constant) of the samples' step."""
    return lfilter([1.0 - pole], [1.0, -pole], x, zi=[pole * x[0]])[0]


class Basis:
    """The flight on the replay grid: inputs, the nominal replay and the measured channels.

    Parameters
    ----------
    flight : Flight
        The checked recording.
    params : VehicleParams
        The nominal vehicle.
    """

    def __init__(self, flight: Flight, params: VehicleParams = NOMINAL) -> None:
        self.flight = flight
        self.params = params
        t_ms = flight.t_ms
        self.t0_ms = int(t_ms[0])
        self.n_grid = int(t_ms[-1] - t_ms[0]) + 1
        self.tick = (t_ms - t_ms[0]).astype(np.int64)
        grid_ms = self.t0_ms + np.arange(self.n_grid)
        self.grid_t_s = grid_ms / 1000.0
        self.row_of_grid = np.searchsorted(t_ms, grid_ms, side="right") - 1
        col = flight.col
        # The EKF's prior attitude at each row (what it predicted before seeing the row's
        # accelerometer), and the attitude held over each grid step.
        T = params.firmware.period_s
        self.phi_prior = np.concatenate([[col["phi"][0]], col["phi"][:-1] + T * col["p"][1:]])
        self.theta_prior = np.concatenate([[col["theta"][0]], col["theta"][:-1] + T * col["q"][1:]])
        self.psi_prior = np.concatenate([[col["psi"][0]], col["psi"][:-1] + T * col["r"][1:]])
        rog = self.row_of_grid
        self.cos_tilt_grid = np.cos(col["phi"][rog]) * np.cos(col["theta"][rog])
        #: Body rates [rad/s] per row with the gyros' slow offset taken out (see
        #: :meth:`_debiased_rates`): what the gyroscopic and lever-arm terms multiply.
        self.rates_debiased = self._debiased_rates()
        self.rates_grid = self.rates_debiased[rog]
        self._targets: np.ndarray | None = None
        self.nominal = self.replay()
        self.cache: dict[tuple, object] = {}
        #: Yaw's Euler rate [rad/s] from the gyros, per row.
        #: The pitch gyro enters through the roll angle, debiased (a drifting pitch gyro
        #: would yaw a tilted vehicle's integral); the yaw gyro as measured (its drift is
        #: gyro_bias_drift's z).
        phi, theta = self._euler_tilt()
        self.psi_rate_radps = (
            self.rates_debiased[:, 1] * np.sin(phi) + col["r"] * np.cos(phi)
        ) / np.cos(theta)
        #: Yaw [deg] integrated from the gyros (Euler rate), per row.
        self.psi_gyro_deg = np.degrees(self.integrate_once(self.psi_rate_radps[self.row_of_grid]))
        self.channels = self._channels()
        #: The nominal prediction's level-form columns (height and gyro channels).
        self.nominal_columns = self.dynamic_columns(self.nominal_accelerations())

    def _euler_tilt(self) -> tuple[np.ndarray, np.ndarray]:
        """Roll and pitch [rad] per row that turn the gyros into the yaw's Euler rate.

        In flight :meth:`smoothed_attitude`'s: the firmware's estimate lags a drifting roll
        or pitch gyro by ``T b t / (K g)``, and the pitch gyro times that lag in the Euler
        rate put the doublets into the gyro's yaw, where the compass against it read a
        field dipping by 10.8 deg (standard-set flight 7: roll and pitch ramps of 0.35 and
        0.26 deg/s per s, no dip; 0.9 deg with the smoothed tilt). Over the take-off window
        the firmware's: it follows the lift-off causally, where the smoothed attitude,
        missing the yaw rate's coupling into the tilt and smoothing over seconds, errs by
        1-2 deg in a turn of up to 200 deg/s (and a drift has had little time to lag).
        """
        col = self.flight.col
        phi_s, theta_s = self.smoothed_attitude()
        air = np.flatnonzero(self.flight.airborne)
        if len(air) == 0:
            return col["phi"], col["theta"]
        t = self.flight.t_s
        lo, hi = TAKE_OFF_WINDOW_S
        window = (t >= t[air[0]] + lo) & (t <= t[air[0]] + hi)
        return np.where(window, col["phi"], phi_s), np.where(window, col["theta"], theta_s)

    def _debiased_rates(self) -> np.ndarray:
        """``(n, 3)`` gyro rates [rad/s] minus their running median over :data:`GYRO_LEVEL_S`.

        A controlled vehicle's roll, pitch and yaw rates average out within seconds (its tilt
        is bounded, its heading held), so a gyro level that persists for longer is the gyro's
        own offset (a drifting bias reaches tens of deg/s by the end of a flight). In the
        products of rates (gyroscopic coupling, the IMU's centripetal terms) a biased rate
        would make up moments and accelerations that no motor produced; the median keeps a
        doublet's or the take-off turn's few seconds.
        """
        col = self.flight.col
        period_s = self.params.firmware.period_s
        size = max(1, round(GYRO_LEVEL_S / period_s) | 1)
        rates = np.stack([col["p"], col["q"], col["r"]], axis=1)
        level = median_filter(rates, size=(size, 1), mode="nearest")
        return rates - level

    def smoothed_attitude(self) -> tuple[np.ndarray, np.ndarray]:
        """Roll and pitch [rad] per row from the gyros and accelerometers alone, two-sided.

        The integrated gyro is exact over short spans and drifts slowly; the accelerometer's
        tilt (eq 4.13) is unbiased but noisy: a zero-phase low-pass of their difference
        (crossover near 4 s, where the two errors are about equal) added back to the gyro
        integral is about three times more accurate than the firmware's estimate, whose
        0.4 s correction time lets the accelerometer noise through. It never reads the
        compass, so its errors are independent of the compass's noise.
        """
        if "attitude" not in self.cache:
            col = self.flight.col
            g = self.params.body.gravity_mps2
            T = self.params.firmware.period_s
            tilt_acc = (
                np.arcsin(np.clip(col["ay"] / g, -0.5, 0.5)),
                np.arcsin(np.clip(-col["ax"] / g, -0.5, 0.5)),
            )
            b, a = butter(2, 0.05 / (0.5 / T))
            out = []
            for rate, acc in zip((col["p"], col["q"]), tilt_acc, strict=True):
                gyro = np.cumsum(rate) * T
                out.append(gyro + filtfilt(b, a, acc - gyro))
            self.cache["attitude"] = (out[0], out[1])
        return self.cache["attitude"]  # type: ignore[return-value]

    def tilt_reference(self) -> tuple[np.ndarray, np.ndarray]:
        """Roll and pitch [rad] per row from the gyros, held near the level by the EKF prior.

        The Euler rates from the gyros, integrated (the sample at k covers the step to k),
        plus a causal first-order low-pass (:data:`TILT_LEVEL_S`) of the EKF prior's
        difference from that integral: it only uses samples before k's accelerometer, and it
        keeps a drifting gyro's integral within a few degrees of the true tilt.
        """
        if "tilt" not in self.cache:
            col = self.flight.col
            # The axis's own gyro stays as measured (its offset is gyro_bias_drift's to find).
            self.cache["tilt"] = self._tilt_from(col["p"], col["q"])
        return self.cache["tilt"]  # type: ignore[return-value]

    def _tilt_from(self, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Roll and pitch [rad] per row from roll and pitch gyro rates ``p``, ``q`` [rad/s],
        integrated and pulled towards the EKF prior as :meth:`tilt_reference` says."""
        col = self.flight.col
        T = self.params.firmware.period_s
        phi, theta = col["phi"], col["theta"]
        # The other axes' rates enter through the tilt, where a drifting yaw gyro's offset
        # would turn into a roll rate: their debiased values.
        _, qd, rd = self.rates_debiased.T
        rates = (
            p + np.tan(theta) * (qd * np.sin(phi) + rd * np.cos(phi)),
            q * np.cos(phi) - rd * np.sin(phi),
        )
        out = []
        for rate, prior in zip(rates, (self.phi_prior, self.theta_prior), strict=True):
            gyro = np.cumsum(rate) * T
            out.append(gyro + self.level_lowpass(prior - gyro))
        return out[0], out[1]

    def tilt_detrended(self) -> tuple[np.ndarray, np.ndarray]:
        """Roll and pitch [rad] per row as :meth:`tilt_reference`, with the roll and pitch
        gyros' straight-line trend over the airborne rows taken out.

        The true tilt as far as the gyros know it, for an effect that reads the tilt itself
        (drag's low-passed reading). A drifting gyro's bias ramps since power-on (tens of
        deg/s by the end of a flight) and carries :meth:`tilt_reference` tens of degrees
        off (47 deg rms on standard-set flight 24): that is gyro_bias_drift's evidence, not
        the tilt. A controlled vehicle's own rates average out over a flight, so the line
        takes little of its tilt; the 8 s running median of :attr:`rates_debiased` took
        enough of the slow tilt that flights 16 and 25 (a drag, no drift) lost the drag.
        """
        if "tilt_detrended" not in self.cache:
            col = self.flight.col
            t, air = self.flight.t_s, self.flight.airborne
            own = []
            for rate in (col["p"], col["q"]):
                trend = np.polyfit(t[air], rate[air], 1) if air.sum() > 2 else np.zeros(2)
                own.append(rate - np.polyval(trend, t))
            self.cache["tilt_detrended"] = self._tilt_from(own[0], own[1])
        return self.cache["tilt_detrended"]  # type: ignore[return-value]

    def level_lowpass(self, x: np.ndarray) -> np.ndarray:
        """The causal low-pass of :meth:`tilt_reference` (time constant TILT_LEVEL_S), per row."""
        return first_order_lowpass(x, float(np.exp(-self.params.firmware.period_s / TILT_LEVEL_S)))

    # ----------------------------------------------------------------- the actuator chain
    def replay(
        self,
        delay_ms: int = 0,
        tau_s: tuple[float, float, float, float] | None = None,
        scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
    ) -> Replay:
        """The recorded PWM through the actuator chain.

        Parameters
        ----------
        delay_ms : int
            Transport delay [ms] between the written width and the motor.
        tau_s : tuple of 4 float, optional
            Motor time constants [s]; the nominal one for all if not given.
        scale : tuple of 4 float
            Multipliers on each static curve.

        Returns
        -------
        Replay
        """
        motor = self.params.motor
        if tau_s is None:
            tau_s = (motor.time_constant_s,) * 4
        if self._targets is None:
            pwm = self._written_pwm_grid()
            self._targets = np.stack(
                [
                    np.where(pwm[:, i] > 0, motor.omega_ss_radps(pwm[:, i], i), 0.0)
                    for i in range(4)
                ],
                axis=1,
            )
        delay = int(delay_ms)
        targets = self._targets
        if delay > 0:
            # A delay on the 1 ms grid is a shift; before the first write the motors are off.
            targets = np.concatenate([np.zeros((delay, 4)), targets[:-delay]])
        omega = np.empty((self.n_grid + 1, 4))
        for i in range(4):
            target = targets[:, i] * scale[i]
            a = float(np.exp(-GRID_S / tau_s[i]))
            out, _ = lfilter([0.0, 1.0 - a], [1.0, -a], target, zi=[target[0]])
            omega[:-1, i] = out
            omega[-1, i] = a * out[-1] + (1.0 - a) * target[-1]
        k_t = self.params.rotor.thrust_coeff_N_per_radps2
        thrust = 0.5 * k_t * (omega[:-1] ** 2 + omega[1:] ** 2)
        return Replay(omega[:-1], thrust)

    def _written_pwm_grid(self) -> np.ndarray:
        """The width each motor was last written [us] at every grid instant, ``(G, 4)``.

        A tick missing from the recording (a lost line, or every other tick under a
        telemetry divider of 2) was still written by the firmware: it is filled in at the
        period's spacing by linear interpolation between the rows beside it. Holding the
        earlier row instead would delay the replay by half the gap on average, which reads
        as a slower motor or a larger inertia.
        """
        t_ms = self.flight.t_ms
        pwm = self.flight.pwm_us.astype(float)
        period_ms = round(self.params.firmware.period_s * 1000)
        gaps = np.flatnonzero(np.diff(t_ms) > 1.5 * period_ms)
        if len(gaps):
            fill = np.concatenate(
                [
                    np.arange(t_ms[i] + period_ms, t_ms[i + 1] - period_ms // 2, period_ms)
                    for i in gaps
                ]
            )
            both = np.concatenate([t_ms, fill])
            order = np.argsort(both, kind="stable")
            filled = np.stack([np.interp(fill, t_ms, pwm[:, i]) for i in range(4)], axis=1)
            # A motor stopped on either side stays stopped (0 means not driven, not 0 us).
            stopped = np.stack(
                [np.interp(fill, t_ms, (pwm[:, i] <= 0).astype(float)) > 0 for i in range(4)],
                axis=1,
            )
            filled[stopped] = 0.0
            t_ms, pwm = both[order], np.concatenate([pwm, filled])[order]
        grid_ms = self.t0_ms + np.arange(self.n_grid)
        row = np.searchsorted(t_ms, grid_ms, side="right") - 1
        return np.where(row[:, None] >= 0, pwm[np.maximum(row, 0)], 0.0)

    def accelerations(self, thrust_N: np.ndarray) -> dict[str, np.ndarray]:
        """Vertical and angular accelerations on the grid from rotor thrusts.

        Parameters
        ----------
        thrust_N : numpy.ndarray
            ``(G, 4)`` thrusts [N].

        Returns
        -------
        dict
            ``"z"``: height acceleration up [m/s^2] without gravity; ``"p"``, ``"q"``,
            ``"r"``: body angular accelerations from the thrust moments [rad/s^2].
        """
        body, rotor = self.params.body, self.params.rotor
        ix, iy, iz = body.inertia_kgm2
        f1, f2, f3, f4 = thrust_N.T
        d = body.arm_m
        return {
            "z": thrust_N.sum(axis=1) * self.cos_tilt_grid / body.mass_kg,
            "p": (f2 - f4) * d / ix,
            "q": (f1 - f3) * d / iy,
            "r": rotor.yaw_arm_m * (f1 - f2 + f3 - f4) / iz,
        }

    def nominal_accelerations(self, replay: Replay | None = None) -> dict[str, np.ndarray]:
        """Nominal accelerations including gravity and the gyroscopic coupling terms."""
        acc = self.accelerations((replay or self.nominal).thrust_N)
        ix, iy, iz = self.params.body.inertia_kgm2
        p, q, r = self.rates_grid.T
        acc["z"] = acc["z"] - self.params.body.gravity_mps2
        acc["p"] = acc["p"] + (iy - iz) * q * r / ix
        acc["q"] = acc["q"] + (iz - ix) * p * r / iy
        acc["r"] = acc["r"] + (ix - iy) * p * q / iz
        return acc

    # ------------------------------------------------------------------- integration
    def integrate_once(self, f_grid: np.ndarray) -> np.ndarray:
        """Integral from the grid's start to each row's time, at every row [unit s]."""
        c = np.concatenate([[0.0], np.cumsum(f_grid) * GRID_S])
        return c[self.tick]

    def integrate_twice(self, f_grid: np.ndarray) -> np.ndarray:
        """Double integral from the grid's start to each row's time, at every row [unit s^2]."""
        v = np.concatenate([[0.0], np.cumsum(f_grid) * GRID_S])
        pos = np.concatenate([[0.0], np.cumsum(0.5 * (v[:-1] + v[1:])) * GRID_S])
        return pos[self.tick]

    def dynamic_columns(self, acc: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Grid accelerations -> level-form columns of the height and gyro channels."""
        out: dict[str, np.ndarray] = {}
        for name, f in acc.items():
            if name not in self.channels:
                continue
            rows = self.channels[name].rows
            if name == "z":
                out[name] = self.integrate_twice(f)[rows]
            else:
                out[name] = self.integrate_once(f)[rows]
        return out

    def at_rows(self, name: str, values: np.ndarray) -> np.ndarray:
        """Per-row values picked at a channel's samples."""
        return values[self.channels[name].rows]

    # ---------------------------------------------------------------------- channels
    def _segments(self, rows: np.ndarray, max_s: float) -> np.ndarray:
        """Segment ids for contiguous airborne stretches, cut into pieces of at most max_s."""
        t = self.flight.t_s[rows]
        seg = np.full(len(rows), -1, dtype=np.int64)
        gap = np.concatenate([[True], np.diff(t) > 0.05])
        next_id = 0
        starts = [*np.flatnonzero(gap).tolist(), len(rows)]
        for a, b in itertools.pairwise(starts):
            span = t[b - 1] - t[a]
            pieces = max(1, int(np.ceil(span / max_s - 1e-9)))
            edges = t[a] + span * np.arange(pieces + 1) / pieces
            piece = np.clip(np.searchsorted(edges, t[a:b], side="right") - 1, 0, pieces - 1)
            for k in range(pieces):
                members = np.flatnonzero(piece == k) + a
                if len(members) and t[members[-1]] - t[members[0]] >= MIN_SEGMENT_S:
                    seg[members] = next_id
                    next_id += 1
        return seg

    def _channels(self) -> dict[str, Channel]:
        flight, params = self.flight, self.params
        col = flight.col
        g = params.body.gravity_mps2
        sens = params.sensors
        acc = self.nominal_accelerations()
        channels: dict[str, Channel] = {}
        lost = self._lost_control()
        air = flight.airborne & ~lost

        # Height: range reads d along body z; h = d cos(phi) cos(theta).
        z = col["z"]
        ok = air & flight.range_update & (z < RANGE_HOLD_FROM_M)
        rows = np.flatnonzero(ok)
        cos_tilt = np.cos(col["phi"]) * np.cos(col["theta"])
        h_meas = z * cos_tilt
        denom = 100.0 * z + sens.range_offset_cm
        sigma = sens.range_noise_rms_count * denom**2 / (100.0 * sens.range_numerator)
        h_pred = self.integrate_twice(acc["z"])
        channels["z"] = self._make("z", "m", rows, (h_meas - h_pred)[rows], 1.0 / sigma[rows], 1)

        # Gyro rates: after offsets, in body axes; a sample with any gyro at its +-300 deg/s
        # stop is left out (the level form compares the reading itself).
        rate_max = np.max(np.abs(np.stack([col["p"], col["q"], col["r"]])), axis=0)
        acc_max = np.max(np.abs(np.stack([col["ax"], col["ay"], col["az"]])), axis=0)
        unsaturated = (rate_max < 0.98 * sens.gyro_saturation_radps) & (
            acc_max < 0.98 * sens.accel_saturation_mps2
        )
        rows = np.flatnonzero(air & unsaturated)
        for name in ("p", "q", "r"):
            pred = self.integrate_once(acc[name])
            channels[name] = self._make(
                name, "rad/s", rows, (col[name] - pred)[rows], np.ones(len(rows)), 0
            )

        # Accelerometer (eq 4.13): gravity in body axes minus the IMU lever-arm terms; x and
        # y against the gyro-integrated tilt, z against the EKF prior (its tilt enters z at
        # second order only).
        rx, ry, rz = sens.imu_position_m
        del rx, ry
        p, q, r = self.rates_debiased.T
        pdot = np.concatenate([[0.0], np.diff(self.integrate_once(acc["p"]))]) / 0.02
        qdot = np.concatenate([[0.0], np.diff(self.integrate_once(acc["q"]))]) / 0.02
        lever_x = qdot * rz + p * r * rz
        lever_y = -pdot * rz + q * r * rz
        lever_z = -rz * (p**2 + q**2)
        z_offset = g - sens.accel_z_firmware_offset_count * sens.accel_count_mps2
        php, thp = self.phi_prior, self.theta_prior
        phr, thr = self.tilt_reference()
        #: The nominal readings' gravity part (eq 4.13) per row [m/s^2].
        self.accel_gravity = {
            "ax": -g * np.sin(thr),
            "ay": g * np.cos(thr) * np.sin(phr),
            "az": g * np.cos(thp) * np.cos(php),
        }
        self.accel_nominal = {
            "ax": self.accel_gravity["ax"] - lever_x,
            "ay": self.accel_gravity["ay"] - lever_y,
            "az": self.accel_gravity["az"] - z_offset - lever_z,
        }
        T = params.firmware.period_s
        gyro_psd = sens.gyro_psd_on_deg2ps2_per_hz
        accel_psd = sens.accel_psd_on_m2ps4_per_hz
        for name, gyro_axis in (("ax", 1), ("ay", 0)):
            # The level is g times the gyro integral's error: a random walk whose step is g
            # times the gyro noise over one tick, against the accelerometer's white noise.
            step = g * np.radians(np.sqrt(gyro_psd[gyro_axis] / T)) * T
            ratio = step**2 / (accel_psd[0 if name == "ax" else 1] / T)
            res = col[name] - self.accel_nominal[name]
            ch = self._make(name, "m/s^2", rows, res[rows], np.ones(len(rows)), 0)
            ch.level_ratio = float(ratio)
            channels[name] = ch
        res = col["az"] - self.accel_nominal["az"]
        channels["az"] = self._make("az", "m/s^2", rows, res[rows], np.ones(len(rows)), -1)

        # Compass: the heading against the gyro's integrated yaw (Euler rate), free offset
        # and drift per segment (the gyro's calibration residual).
        psi_gyro = self.psi_gyro_deg
        heading = np.degrees(np.unwrap(np.radians(col["heading"])))
        y = np.degrees(np.unwrap(np.radians(heading + psi_gyro))) - self._level_field_error_deg()
        channels["heading"] = self._make("heading", "deg", rows, y[rows], np.ones(len(rows)), 1)
        channels.update(self._take_off_channels(y, unsaturated))

        # At rest on the floor (motors stopped): sensors against their calibrated rest values.
        # After a crash (an airborne stretch that ended out of control) the craft need not
        # lie level: its rest readings are no calibration.
        ended_lost = np.zeros(flight.n, bool)
        for _, b in runs(flight.airborne):
            ended_lost[b - 1] = lost[b - 1]
        crashed = np.cumsum(ended_lost) > 0
        # For a while after the motors stop the craft still moves (the rotors spin down and
        # their reaction torque yaws it): not yet rest.
        motors_on = flight.pwm_us.max(axis=1) > 0
        powered_t = np.where(motors_on, flight.t_s, -np.inf)
        settled = flight.t_s - np.maximum.accumulate(powered_t) > SETTLE_AFTER_STOP_S
        rest = np.flatnonzero(flight.at_rest & ~crashed & settled)
        if len(rest) >= 50:
            # Not prewhitened: with the motors off the noise is the sensors' own, and the
            # structure sought is the level itself, which an AR(2) filter fitted to it
            # would take for a unit root and remove (a 0.12 m/s^2 bias at rest, 3.4 noise
            # scales, kept under a tenth of its chi-square).
            rest_value = {
                "ax": 0.0,
                "ay": 0.0,
                "az": sens.accel_z_firmware_offset_count * sens.accel_count_mps2,
            }
            for name in ("p", "q", "r"):
                # Roll and pitch keep their level: the boot calibration zeroed them, so a
                # level after landing is bias gathered in flight. Yaw gets a free offset:
                # a landed vehicle often still turns on the floor.
                order = 0 if name == "r" else -1
                channels[f"rest_{name}"] = Channel(
                    f"rest_{name}",
                    "rad/s",
                    rest,
                    flight.t_s[rest],
                    col[name][rest],
                    np.ones(len(rest)),
                    np.full(len(rest), 0 if order == 0 else -1, dtype=np.int64),
                    order,
                    sens.gyro_count_radps / np.sqrt(12.0),
                    # The rest after landing sits in the last time block: cross-validated
                    # on pieces of its own span, or no held-out block could test it.
                    own_cv_blocks=True,
                    whiten=False,
                )
            off_level_mps2 = np.hypot(
                np.hypot(col["ax"][rest], col["ay"][rest]), col["az"][rest] - rest_value["az"]
            )
            level = float(np.median(off_level_mps2)) <= LEVEL_REST_MAX_MPS2
            accel_at_rest = ("ax", "ay", "az") if level else ()
            if not level and sliding_level(
                col["ax"][rest], col["ay"][rest], col["az"][rest], rest_value["az"]
            ):
                accel_at_rest = ("az",)
            for name in accel_at_rest:
                channels[f"rest_{name}"] = Channel(
                    f"rest_{name}",
                    "m/s^2",
                    rest,
                    flight.t_s[rest],
                    col[name][rest] - rest_value[name],
                    np.ones(len(rest)),
                    np.full(len(rest), -1, dtype=np.int64),
                    -1,
                    sens.accel_count_mps2 / np.sqrt(12.0),
                    own_cv_blocks=True,
                    whiten=False,
                )
        # The range at rest: clipped at the ADC's top, so the nominal reading is one value; a
        # range finder reading high lifts it off the clip. Before the motors first start the
        # vehicle stands still too (the 1 s wait above is for the spin-down's vibration).
        first_on = int(np.argmax(motors_on)) if motors_on.any() else flight.n
        standing = flight.at_rest & ~crashed & settled
        standing[:first_on] = True
        rows = np.flatnonzero(standing & (col["z"] < REST_BELOW_M))
        # A constant against the print's millimetre step: half a second of rows is plenty.
        if len(rows) >= 25:
            channels["rest_z"] = Channel(
                "rest_z",
                "m",
                rows,
                flight.t_s[rows],
                col["z"][rows] - round(rest_range_reading_m(params), 3),
                np.ones(len(rows)),
                np.full(len(rows), -1, dtype=np.int64),
                -1,
                RANGE_PRINT_STEP_M / np.sqrt(12.0),
                own_cv_blocks=True,
                # Not prewhitened, like the other rest channels: fitted to an offset's level
                # the AR(2) filter took it for a unit root (AR 0.98 on a 13 mm offset, 4.5 mm
                # above the clip) and kept 22 of its chi-square of about 9000.
                whiten=False,
            )
        return channels

    def _level_field_error_deg(self) -> np.ndarray:
        """What the nominal 2-axis compass reads [deg] beyond ``-psi`` in a level field, per row.

        The compass lies in the frame's plane, so even a field without dip is read as its
        tilted projection: an error of about ``-phi theta``, second order at hover but first
        order in the roll under a steady pitch (a weak motor's pitched the vehicle by 12 deg
        on a multi-set flight, and the error, 0.34 deg rms, was fitted as a field dipping by
        -10 deg). The tilt is :meth:`smoothed_attitude`'s, which never reads the compass.
        """
        phi, theta = self.smoothed_attitude()
        psi = self.psi_prior
        reading = compass_reading_deg(phi, theta, psi, 0.0)
        return (reading + np.degrees(psi) + 180.0) % 360.0 - 180.0

    def _take_off_channels(self, y_deg: np.ndarray, unsaturated: np.ndarray) -> dict[str, Channel]:
        """The compass against the gyro's yaw around the take-off, in one piece.

        ``heading_turn``: over the take-off window with one free offset, so the heading change
        of the take-off turn is compared with the gyro's; ``heading_rest``: the rows before
        the first airborne one with no free offset, the heading of a vehicle set down facing
        north (MODEL.md's zero state) or the declared set-down heading, against the
        firmware's truncation.
        """
        flight = self.flight
        t = flight.t_s
        # The gyro's yaw by the trapezoid rule: the held-rate sum lags the turn by half a
        # tick, T r / 2, a degree at the take-off turn's 100 deg/s, and in this window
        # that lag would follow the heading. The rate at a sample is the gyro's, whose
        # noise is independent of the compass's.
        psi_rate = self.psi_rate_radps
        half_tick = 0.5 * self.params.firmware.period_s
        y_deg = y_deg + np.degrees(half_tick * (psi_rate - psi_rate[0]))
        air = np.flatnonzero(flight.airborne)
        t_air = t[air[0]]
        lo, hi = TAKE_OFF_WINDOW_S
        window = (t >= t_air + lo) & (t <= t_air + hi) & unsaturated
        rows = np.flatnonzero(window)
        out: dict[str, Channel] = {}
        if len(rows) < 50:
            return out
        turn = self._make("heading_turn", "deg", rows, y_deg[rows], np.ones(len(rows)), 0)
        turn.own_cv_blocks = True
        turn.whiten = False
        out["heading_turn"] = turn
        rest = rows[t[rows] < t_air]
        if len(rest) >= 50:
            # Wrapped around its circular mean, so a start near south does not split.
            v = np.radians(y_deg[rest])
            mean = np.arctan2(np.mean(np.sin(v)), np.mean(np.cos(v)))
            # reading = -(psi + offset): a declared set-down heading is added back, so the
            # channel holds minus the offset from any start, as from a north one.
            declared = np.radians(flight.set_down_heading_deg or 0.0)
            centre = np.angle(np.exp(1j * (mean + declared)))
            level = np.degrees(centre + np.angle(np.exp(1j * (v - mean))))
            out["heading_rest"] = Channel(
                "heading_rest",
                "deg",
                rest,
                t[rest],
                level + HEADING_TRUNCATION_DEG,
                np.ones(len(rest)),
                np.full(len(rest), -1, dtype=np.int64),
                -1,
                own_cv_blocks=True,
            )
        return out

    def _lost_control(self) -> np.ndarray:
        """Rows from shortly before a tilt beyond LOST_CONTROL_DEG until the tilt has stayed
        under it for LOST_CONTROL_RECOVERY_S, or to the end of that airborne stretch: a
        tumble or a crash is ground contact, which the model leaves out. A vehicle that
        comes back (a weak motor or an offset centre of mass holds it near the limit, and a
        doublet takes it over for a moment) flies on under control, and is kept."""
        flight = self.flight
        t = flight.t_s
        tilt = np.degrees(np.maximum(np.abs(flight.col["phi"]), np.abs(flight.col["theta"])))
        lost = np.zeros(flight.n, bool)
        for a, b in runs(flight.airborne):
            # Per stretch over the limit, from its first row's lead to its last row's recovery.
            for i, j in runs(tilt[a:b] > LOST_CONTROL_DEG):
                lost[a:b] |= (t[a:b] >= t[a + i] - LOST_CONTROL_LEAD_S) & (
                    t[a:b] <= t[a + j - 1] + LOST_CONTROL_RECOVERY_S
                )
            # Lost when the stretch ends: it ended in the tumble, on the floor.
            if lost[b - 1]:
                lost[a:b] |= t[a:b] >= t[a + int(np.argmax(lost[a:b]))]
        return lost

    def _make(
        self, name: str, unit: str, rows: np.ndarray, y: np.ndarray, w: np.ndarray, order: int
    ) -> Channel:
        if order < 0:
            seg = np.full(len(rows), -1, dtype=np.int64)
            keep = np.ones(len(rows), bool)
        else:
            seg = self._segments(rows, SEGMENT_S[name])
            keep = seg >= 0
        return Channel(
            name, unit, rows[keep], self.flight.t_s[rows[keep]], y[keep], w[keep], seg[keep], order
        )
