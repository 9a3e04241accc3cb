"""An imported flight against the vehicle identified from data, as the residual bases that
:mod:`quadgs.analyzer.locate`, :mod:`quadgs.analyzer.select` and :mod:`quadgs.analyzer.report`
read: the same :class:`~quadgs.analyzer.model.Channel` objects as the thesis twin's
:class:`~quadgs.analyzer.model.Basis` makes, in the imported time base.

Channels (the nominal model's prediction subtracted; airborne samples only):

- ``thrust`` [m/s^2]: the specific thrust along the body's up axis minus ``k sum(u_lag^2)``.
  With a reference flight ``k`` is the reference's and the level is absolute (a mass change
  shows as an offset); else ``k`` is this flight's and one free level is removed.
- ``moment_roll``, ``moment_pitch``, ``moment_yaw`` [one motor's thrust times the arm]: per
  block of :data:`BLOCK_S`, the mean moment the motor commands make over the mean command.
  A healthy vehicle's angular rate ends a block about where it started, so the commanded
  moments balance; a weak motor leaves a mean moment along its own arm and of its own spin.
- ``fx``, ``fy`` [m/s^2]: the body-horizontal specific force (zero for a drag-free rotor
  craft), each with a free level (an accelerometer bias, a tilt offset), when the flight
  has some forward flight.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from scipy.ndimage import uniform_filter1d

from quadgs.analyzer.flight import REGIMES
from quadgs.analyzer.identified import (
    AIRBORNE_ABOVE_M,
    CONTACT_MARGIN_S,
    LOST_CONTROL_DEG,
    IdentifiedVehicle,
    Samples,
    flat_out,
    geometry_of,
    identify,
    lagged_square,
    samples_of,
)
from quadgs.analyzer.identified_effects import MOMENT_AXES
from quadgs.analyzer.identified_evidence import (
    BatteryEvidence,
    FloorEvidence,
    balance_lines,
    battery_evidence,
    battery_lines,
    esc_lines,
    floor_evidence,
    floor_lines,
    plot_battery,
    plot_floor,
    vibration_lines,
)
from quadgs.analyzer.model import Channel
from quadgs.importers.phases import Phases, locate_phases
from quadgs.importers.table import FlightTable

#: Rate [Hz] of the thrust and horizontal channels (samples averaged in groups).
CHANNEL_RATE_HZ = 25.0
#: Width [s] of the moving mean that takes the voltage's trend.
SAG_SMOOTH_S = 5.0
#: Longest block [s] of the moment balance.
BLOCK_S = 2.0
#: Fewest blocks of the moment balance (a short flight gets shorter blocks).
MIN_BLOCKS = 24
#: Shortest block [s].
MIN_BLOCK_S = 0.25
#: Spread of the motor command shares below which every motor counts as equally loaded.
EQUAL_SHARE = 0.001
#: Smallest noise scale [arm thrust] of a block's moment imbalance: about what a healthy
#: vehicle's motor spread and centre-of-mass offset leave (a simulated flight's blocks are
#: far more alike than that, and would make every percent of imbalance look significant).
MOMENT_SIGMA_FLOOR = 0.03
#: Ground effect is tested when the airborne heights reach below this [m].
GROUND_EFFECT_BELOW_M = 1.5
#: Drag is tested when 5 % of the airborne time is faster than this [m/s].
FORWARD_FLIGHT_MPS = 1.0
#: Height [m] below which a hover counts as low.
LOW_HOVER_BELOW_M = 1.0
#: Time [s] after take-off and before touch-down labelled take-off and landing.
TRANSITION_S = 2.0
#: Mean hover command [0-1] above which the summary says there is little margin: a healthy
#: multirotor hovers near half of its full command.
LITTLE_MARGIN_COMMAND = 0.7


#: A sample stands for at most this many typical sample steps of time.
GAP_STEPS = 3.0


def sample_seconds(t_s: np.ndarray, mask: np.ndarray) -> float:
    """Seconds [s] the samples of ``mask`` stand for: each the step to the next sample, up to
    :data:`GAP_STEPS` typical steps. On an uneven time base (an old text log's rows, whose
    times are rebuilt in bursts) a count times the median step says less than the flight."""
    if len(t_s) < 2:
        return 0.0
    step = np.diff(t_s, append=t_s[-1])
    step = np.minimum(step, GAP_STEPS * float(np.median(step[:-1])))
    return float(np.sum(step[mask]))


@dataclass(frozen=True)
class ImportedFlight:
    """What the windows, the regimes and the report need of an imported flight.

    Attributes
    ----------
    name : str
        The log's file name.
    t_s : numpy.ndarray
        Sample times [s] in the imported time base (the motor command's).
    regime : numpy.ndarray
        Index into :data:`quadgs.analyzer.flight.REGIMES` per sample.
    airborne : numpy.ndarray
        bool per sample.
    warnings : list of str
        What the log lacks and what was assumed instead.
    """

    name: str
    t_s: np.ndarray
    regime: np.ndarray
    airborne: np.ndarray
    warnings: list[str]

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.t_s)

    @property
    def duration_s(self) -> float:
        """Span of the samples [s]."""
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def airborne_s(self) -> float:
        """Time [s] of the analysed samples (``airborne``): each stands for the step to the
        next, up to :data:`GAP_STEPS` typical steps (a log's pause is no flight)."""
        return sample_seconds(self.t_s, self.airborne)

    def regime_name(self, mask: np.ndarray) -> str:
        """The most common regime among the samples of ``mask``."""
        labels = self.regime[mask]
        if len(labels) == 0:
            return REGIMES[0]
        return REGIMES[int(np.bincount(labels, minlength=len(REGIMES)).argmax())]


def _regimes(s: Samples) -> np.ndarray:
    out = np.zeros(s.n, dtype=np.int64)
    air = s.airborne
    low = np.nan_to_num(s.height_m, nan=np.inf) < LOW_HOVER_BELOW_M
    out[air & low] = REGIMES.index("low hover")
    out[air & ~low] = REGIMES.index("high hover")
    out[air & ((s.speed_mps > 1.0) | (s.tilt_deg > 10.0))] = REGIMES.index("manoeuvre")
    rows = np.flatnonzero(air)
    if len(rows):
        first, last = s.t_s[rows[0]], s.t_s[rows[-1]]
        out[air & (s.t_s < first + TRANSITION_S)] = REGIMES.index("take-off")
        out[air & (s.t_s > last - TRANSITION_S)] = REGIMES.index("landing")
    return out


class IdentifiedBasis:
    """An imported flight's residual channels against its identified vehicle.

    Parameters
    ----------
    table : FlightTable
        The imported flight.
    reference : FlightTable, optional
        A flight of the same vehicle: the nominal thrust per command is its, and a mass
        change is tested against it.
    phases : Phases, optional
        The located flight (:func:`quadgs.importers.phases.locate_phases` of ``table``, made
        here when not given): its airborne time is the one the notes state and read the
        vibration and the ESCs over; the model is fitted to the analysed samples
        (:attr:`analysed_s`, :meth:`analysed_words` says how they differ from it).

    Raises
    ------
    AnalysisError
        When the log cannot identify a vehicle (no motor command, no attitude, too little
        airborne time).
    """

    def __init__(
        self,
        table: FlightTable,
        reference: FlightTable | None = None,
        phases: Phases | None = None,
    ) -> None:
        self.table = table
        self.reference = reference
        self.phases = locate_phases(table) if phases is None else phases
        #: Designs of candidates, as :func:`analyzer.select.build_term` keeps them.
        self.cache: dict[tuple, object] = {}
        s = samples_of(table)
        self.samples = s
        warnings = [*table.warnings]
        warnings += s.warnings
        M = s.u.shape[1]
        geometry = geometry_of(table, M) if M > 1 else None
        if geometry is None and M > 1:
            warnings.append(
                f"the log does not say where its {M} motors are "
                f"({table.vehicle.frame or 'frame'} unknown): the weak-motor test is not run"
            )
        elif geometry is not None and geometry.source.startswith("assumed"):
            warnings.append(f"motor positions {geometry.source}")
        self.vehicle: IdentifiedVehicle = identify(
            s,
            geometry,
            f"this flight's {sample_seconds(s.t_s, s.airborne):.0f} s of analysed samples",
        )
        self.reference_vehicle: IdentifiedVehicle | None = None
        if self.reference is not None:
            self.reference_vehicle = identify(
                samples_of(self.reference),
                geometry_of(self.reference, M),
                f"the reference flight {Path(self.reference.path).name}",
            )
        self.flight = ImportedFlight(
            Path(table.path).name, s.t_s, _regimes(s), s.airborne, warnings
        )
        self.lagged = lagged_square(s.t_s, s.u, self.vehicle.lag_s)
        ref = self.reference_vehicle
        #: Specific thrust per unit of sum(u_lag^2) [m/s^2] of the nominal model.
        self.thrust_gain_mps2 = (ref or self.vehicle).thrust_gain_mps2
        self.air_rows = np.flatnonzero(s.airborne)
        self.channels: dict[str, Channel] = {}
        #: Each pooled channel's rows (samples) and the starts of its groups.
        self.rows_of: dict[str, np.ndarray] = {}
        self._starts: dict[str, np.ndarray] = {}
        self._thrust_channel()
        self.sag_variable, self.sag_words = self._sag_variable()
        h = s.height_m[self.air_rows]
        self.has_height = bool(np.isfinite(h).all() and np.nanmin(h) < GROUND_EFFECT_BELOW_M)
        if not self.has_height and np.isfinite(s.height_m).any():
            warnings.append(
                f"the flight never comes below {GROUND_EFFECT_BELOW_M} m (or its height has "
                "gaps): ground effect is not tested"
            )
        self.block_rows: list[np.ndarray] = []
        if geometry is not None:
            self._moment_channels()
        self._horizontal_channels(warnings)

    # ------------------------------------------------------------------ the channels
    def _groups(self, rows: np.ndarray) -> np.ndarray:
        """Starts (positions into ``rows``) of the groups of :meth:`pool`."""
        dt = float(np.median(np.diff(self.samples.t_s)))
        k = max(1, int(1.0 / dt // CHANNEL_RATE_HZ))
        return np.arange(0, len(rows), k)

    def pool(self, name: str, values: np.ndarray) -> np.ndarray:
        """Values at a channel's own rows (airborne samples, for ``thrust``) averaged into
        the channel's samples: :data:`CHANNEL_RATE_HZ` is plenty for effects that change
        over seconds, and keeps the stacked regression small."""
        starts = self._starts[name]
        counts = np.diff(np.append(starts, len(values)))
        return np.add.reduceat(values, starts) / counts

    def _pooled_channel(self, name: str, rows: np.ndarray, y: np.ndarray, order: int) -> None:
        starts = self._groups(rows)
        self._starts[name] = starts
        self.rows_of[name] = rows
        n = len(starts)
        middle = np.minimum(starts + np.diff(np.append(starts, len(rows))) // 2, len(rows) - 1)
        self.channels[name] = Channel(
            name,
            "m/s^2",
            rows[middle],
            self.pool(name, self.samples.t_s[rows]),
            self.pool(name, y),
            np.ones(n),
            np.zeros(n, dtype=np.int64),
            order,
            # Not whitened: what the nominal model leaves here is mostly slow (a ramp, an
            # offset), and a filter fitted to it would keep only its fast remainder, where
            # the interpolated voltage and the differentiated velocity are least exact.
            # The robust Wald statistic's covariance carries the correlation instead.
            whiten=False,
        )

    def _thrust_channel(self) -> None:
        s, rows = self.samples, self.air_rows
        S = self.lagged.sum(axis=1)[rows]
        y = s.thrust_mps2[rows] - self.thrust_gain_mps2 * S
        # Against a reference flight the level is absolute (a mass change is an offset).
        self._pooled_channel("thrust", rows, y, -1 if self.reference_vehicle is not None else 0)

    @cached_property
    def battery(self) -> BatteryEvidence:
        """The battery and the thrust per command as the log measures them."""
        return battery_evidence(self.table, self.samples, self.lagged)

    @cached_property
    def floor(self) -> FloorEvidence | None:
        """Thrust per command near the floor as the log measures it, or None where it
        cannot (see :func:`floor_evidence`)."""
        return floor_evidence(self.samples, self.lagged)

    def nominal_thrust(self) -> np.ndarray:
        """The nominal model's specific thrust [m/s^2] at each airborne sample."""
        return self.thrust_gain_mps2 * self.lagged.sum(axis=1)[self.air_rows]

    def _sag_variable(self) -> tuple[np.ndarray, str]:
        """The battery's state per airborne sample: ``(V / V_0)^2 - 1`` with a voltage, else
        the share of the flight's energy drawn so far (0 at the start, 1 at the end)."""
        s, rows = self.samples, self.air_rows
        if s.voltage_v is not None:
            v0 = self.vehicle.start_voltage_v or float(np.median(s.voltage_v[rows][:50]))
            # The charge's trend, not the sag under each burst of load (which a logged
            # voltage, sampled slower than the motors, smears in time).
            dt = float(np.median(np.diff(s.t_s)))
            v = uniform_filter1d(s.voltage_v, max(1, round(SAG_SMOOTH_S / dt)), mode="nearest")
            return (v[rows] / v0) ** 2 - 1.0, "as the battery voltage fell"
        dt = float(np.median(np.diff(s.t_s)))
        S_all = self.lagged.sum(axis=1)
        drawn = np.cumsum(np.where(s.airborne, S_all, 0.0)) * dt
        return (
            (drawn / max(drawn[-1], 1e-9))[rows],
            "as the flight went on (energy drawn; the log has no voltage)",
        )

    def _moment_channels(self) -> None:
        s, rows = self.samples, self.air_rows
        G = self.vehicle.geometry.moment_rows  # type: ignore[union-attr]
        span = float(s.t_s[rows[-1]] - s.t_s[rows[0]])
        block_s = float(np.clip(span / MIN_BLOCKS, MIN_BLOCK_S, BLOCK_S))
        # Blocks of the airborne samples, cut at gaps (a touch-down between two flights).
        t = s.t_s[rows]
        index = np.floor((t - t[0]) / block_s).astype(np.int64)
        blocks = [rows[index == k] for k in np.unique(index)]
        blocks = [b for b in blocks if len(b) > 10]
        if len(blocks) < MIN_BLOCKS // 2:
            return
        F = self.lagged
        fbar = np.array([F[b].mean(axis=0) for b in blocks])
        norm = fbar.mean(axis=1, keepdims=True)
        #: Each block's mean moment imbalance over its mean command, in arm units.
        v = (fbar @ G.T) / norm
        self.block_rows = blocks
        #: Each motor's share of the work per block (1 for an even share).
        self.block_share = fbar / norm
        self.block_t_s = np.array([s.t_s[b[0]] for b in blocks])
        mid = np.array([b[len(b) // 2] for b in blocks])
        for k, name in enumerate(MOMENT_AXES):
            self.channels[name] = Channel(
                name,
                "arm thrust",
                mid,
                s.t_s[mid],
                v[:, k],
                np.ones(len(blocks)),
                np.zeros(len(blocks), dtype=np.int64),
                -1,
                sigma_floor=MOMENT_SIGMA_FLOOR,
                whiten=False,
            )

    def _horizontal_channels(self, warnings: list[str]) -> None:
        s = self.samples
        if s.horizontal_mps2 is None or s.v_body_mps is None:
            warnings.append("the log has no horizontal specific force: drag is not tested")
            return
        ok = s.airborne & np.isfinite(s.horizontal_mps2).all(axis=1)
        ok &= np.isfinite(s.v_body_mps).all(axis=1)
        rows = np.flatnonzero(ok)
        if len(rows) < 100 or np.percentile(np.abs(s.v_body_mps[rows]), 95) <= FORWARD_FLIGHT_MPS:
            warnings.append(
                "the flight has hardly any forward flight (95 % of the time below "
                f"{FORWARD_FLIGHT_MPS:g} m/s): drag is not tested"
            )
            return
        for k, name in enumerate(("fx", "fy")):
            self._pooled_channel(name, rows, s.horizontal_mps2[rows, k], 0)

    # ------------------------------------------------------------------ what the stages read
    def variables(self) -> dict[str, np.ndarray]:
        """Per-sample conditioning variables of the windows (:mod:`analyzer.locate`)."""
        s = self.samples
        dt = float(np.median(np.diff(s.t_s)))
        S_all = self.lagged.sum(axis=1)
        drawn = np.cumsum(np.where(s.airborne, S_all, 0.0)) * dt
        return {
            "height": np.nan_to_num(s.height_m),
            "time": s.t_s,
            "energy": drawn / max(drawn[-1], 1e-9),
            "speed": s.speed_mps,
            "command": s.u.mean(axis=1),
            "tilt": s.tilt_deg,
        }

    def saturation(self, motor: int, from_s: float) -> tuple[float, float | None]:
        """Seconds motor ``motor`` (1-based) ran at full command from ``from_s`` [s], and when
        control was lost while it did (the attitude far from its setpoint), or None."""
        s = self.samples
        sat = flat_out(s.u, np.ones(s.n, bool), s.command_top)[0][:, motor - 1]
        dt = float(np.median(np.diff(s.t_s)))
        seconds = float(np.sum(sat & s.airborne & (s.t_s >= from_s)) * dt)
        if np.isfinite(s.attitude_error_deg).any():
            bad = sat & (np.nan_to_num(s.attitude_error_deg) > LOST_CONTROL_DEG)
        else:
            bad = sat & (s.tilt_deg > 2 * LOST_CONTROL_DEG)
        return seconds, (float(s.t_s[np.argmax(bad)]) if bad.any() else None)

    def _margin_notes(self) -> list[str]:
        """What the log says about the vehicle's margin: a hover near full command, motors
        running flat out, the attitude lost while they did."""
        s = self.samples
        air = s.airborne
        out: list[str] = []
        hover = float(np.mean(s.u[air]))
        if hover >= LITTLE_MARGIN_COMMAND:
            out.append(
                f"Flying takes a mean command of {hover:.2f} of full: little margin to climb or "
                "to correct (a healthy multirotor hovers near half): the vehicle is underpowered "
                "for its weight, or its battery or motors are weak."
            )
        at_top, top = flat_out(s.u, air, s.command_top)
        dt = float(np.median(np.diff(s.t_s)))
        any_top = at_top.any(axis=1)
        if any_top.sum() * dt >= 1.0:
            first = float(s.t_s[np.argmax(any_top)])
            where = (
                f"its top ({top:.2f} of the output range: MOT_SPIN_MAX)"
                if s.command_top is not None
                else f"the highest command the log shows ({top:.2f})"
            )
            per_motor = at_top.sum(axis=0) * dt
            which = ", ".join(
                f"motor {k + 1} {per_motor[k]:.1f} s"
                for k in np.argsort(-per_motor)
                if per_motor[k] > 0
            )
            # One column is the collective standing in for every motor (no per-motor log).
            what = (
                "The collective command"
                if s.u.shape[1] == 1
                else f"A motor ({which}; the log's numbering)"
            )
            out.append(
                f"{what} ran flat out at {where} for {any_top.sum() * dt:.1f} s, first at "
                f"{first:.1f} s: there the vehicle had no thrust left to control with, and the "
                "model fitted here does not hold."
            )
        if s.lost_control is not None:
            t_lost, worst = s.lost_control
            # The motor that reached its top first in the 2 s before: the one the
            # controller asked most of as the attitude went (the failed one's opposite, or
            # the failed one itself when it still answers to its command).
            near = (s.t_s >= t_lost - 2.0) & (s.t_s <= t_lost + 0.5)
            top_then = flat_out(s.u, near, s.command_top)[0]
            first = ""
            if s.u.shape[1] > 1 and top_then.any():
                row = int(np.argmax(top_then.any(axis=1)))
                motors = [str(k + 1) for k in np.flatnonzero(top_then[row])]
                first = f" (motor {', '.join(motors)} first, at {s.t_s[row]:.1f} s)"
            out.append(
                f"Control was lost at {t_lost:.1f} s: the attitude went up to {worst:.0f} deg "
                f"from its setpoint while a motor ran flat out{first} (a motor, propeller or "
                "ESC that failed, or too little thrust). The samples from then on describe a "
                "falling or tumbling vehicle, so the model above was identified from the flight "
                "before it."
            )
        return out

    def plots(self, directory: str | Path) -> list[str]:
        """Write the measured evidence beside the fit (``battery.png``, ``floor.png``) into
        ``directory``; the file names written."""
        evidence = self.battery
        out = plot_battery(Path(directory), self.flight.name, self.table, evidence)
        files = [] if out is None else [Path(out).name]
        floor = self.floor
        if floor is not None:
            path = plot_floor(Path(directory), self.flight.name, self.samples, self.lagged, floor)
            files.append(Path(path).name)
        return files

    def diagnostics(self) -> dict[str, object]:
        """The identification's numbers for the JSON (``diagnostics["identified"]``)."""
        out: dict[str, object] = {"nominal": self.vehicle.describe()}
        s = self.samples
        share = s.u[s.airborne].mean(axis=0) / s.u[s.airborne].mean()
        motors: dict[str, object] = {"command_share": [float(x) for x in share]}
        if "moment_roll" in self.channels:
            motors["moment_imbalance"] = [float(np.mean(self.channels[n].y)) for n in MOMENT_AXES]
        out["motors"] = motors
        if self.reference_vehicle is not None:
            out["reference"] = self.reference_vehicle.describe()
        return out

    @property
    def analysed_s(self) -> float:
        """Seconds [s] of samples the model is fitted to and judged on."""
        return self.flight.airborne_s

    def analysed_words(self) -> str:
        """What makes a sample one of the analysed: why they are fewer seconds than the
        located flight's airborne time."""
        s = self.samples
        parts = ["motors above rest"]
        if np.isfinite(s.height_m).any():
            parts.append(f"{100 * AIRBORNE_ABOVE_M:.0f} cm over the height's resting level")
        parts.append(f"{CONTACT_MARGIN_S:g} s from each take-off and touch-down")
        if "landed" in self.table:
            parts.append("not landed by the stack's land detector")
        if any("steps away from the range finder" in w for w in s.warnings):
            parts.append("away from the barometer's steps")
        if s.lost_control is not None:
            parts.append(f"before control was lost at {s.lost_control[0]:.1f} s")
        ph = self.phases
        if ph.height_source:
            # The samples' own line (motors above rest, the height 8 cm over its resting
            # level) reaches lower than the located flight's margin: a low hover a
            # barometer cannot see, or a landing whose last centimetres the motors hold.
            seconds = sample_seconds(s.t_s, s.airborne & ~ph.airborne_at(s.t_s))
            if seconds >= 0.5:
                parts.append(f"{seconds:.0f} s of them outside the located flight")
        return ", ".join(parts)

    def notes(self) -> list[str]:
        """Plain facts beside the findings: the nominal model, how the motors share the work,
        how the stack's own thrust command compares with the thrust the motion shows."""
        out = [self.vehicle.describe()]
        if self.reference_vehicle is not None:
            out.append(self.reference_vehicle.describe())
        else:
            out.append("mass change is only tested against a reference flight (--reference)")
        s, table = self.samples, self.table
        air = s.airborne
        share = s.u[air].mean(axis=0) / s.u[air].mean()
        if len(share) > 1:
            lo, hi = int(np.argmin(share)), int(np.argmax(share))
            shares = ", ".join(f"{i + 1}: {x:.3f}" for i, x in enumerate(share))
            # A simulator's symmetric vehicle gets the same command on every motor: there is
            # no hardest-working motor to name.
            ranking = (
                "every motor gets the same command (within 0.1 %)"
                if share[hi] - share[lo] < EQUAL_SHARE
                else f"motor {hi + 1} works hardest ({100 * (share[hi] - 1):+.1f} %), motor "
                f"{lo + 1} least ({100 * (share[lo] - 1):+.1f} %)"
            )
            out.append(
                "Motor command shares (each motor's mean command over the mean of all, the "
                f"log's numbering): {shares}; {ranking}."
            )
        out += self._margin_notes()
        evidence = self.battery
        out += battery_lines(evidence, s.voltage_v is not None)
        out += vibration_lines(table, self.phases)
        rpm = None
        if "motor_rpm" in table and air.any():
            speeds = np.asarray(table["motor_rpm"].between(s.t_s[air][0], s.t_s[air][-1]), float)
            rpm = np.nanmean(speeds, axis=0) if speeds.ndim == 2 and speeds.size else None
        tilt = float(np.mean(s.tilt_deg[air])) if air.any() else 0.0
        out += balance_lines(self.vehicle.geometry, self.lagged, air, rpm, tilt)
        out += esc_lines(table, self.phases)
        out += floor_lines(self.floor)
        if "thrust_cmd_n" in table and table.vehicle.mass_kg:
            cmd = np.interp(s.t_s, table["thrust_cmd_n"].t_s, table["thrust_cmd_n"].values)
            measured = table.vehicle.mass_kg * s.thrust_mps2[air]
            ratio = float(np.median(cmd[air]) / np.median(measured))
            out.append(
                f"The stack's own thrust command is {ratio:.2f} times the thrust its motion "
                f"shows (median {np.median(cmd[air]):.2f} N against {np.median(measured):.2f} N "
                f"for {table.vehicle.mass_kg:g} kg): its thrust model is off by that factor."
            )
        return out
