"""What a real vehicle's log shows of its battery, its vibration and its motors' balance,
stated beside the fit of
:mod:`quadgs.analyzer.identified_basis` with its number and drawn as ``battery.png``.

These are measurements, not fitted effects: each holds whatever the identified model says,
and each is left out when the log cannot show it.

- The pack's internal resistance: the voltage's fast swings against the current's (each
  with its 30 s moving mean removed, so the slow drain does not count) [ohm].
- Thrust per command as the pack drains: the mean specific thrust over the mean
  ``sum(u_lag^2)`` in 10 s bins of airborne flight. The mean of the specific thrust over a
  bin depends only on the vertical speed at its ends, so it stays exact where the specific
  thrust comes from a noisy height differentiated twice. Compared between the first and the
  last fifth of the analysed time, beside the voltage under load and what ``(V/V_0)^2``
  predicts.
- Vibration: the accelerometer's vibration level and its clipping, where the log has them.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import numpy as np
from scipy.ndimage import uniform_filter1d

from quadgs.analyzer.flight import runs
from quadgs.analyzer.identified import Geometry, Samples
from quadgs.analyzer.identified_effects import FORWARD_TILT_DEG
from quadgs.importers.phases import Phases
from quadgs.importers.table import FlightTable

#: Width [s] of the moving mean removed before the voltage is regressed on the current.
DETREND_S = 30.0
#: Least spread [A] of the detrended current for a resistance to be measured.
CURRENT_SPREAD_A = 1.0
#: Correlation of voltage and current (negative) at least this strong for the resistance.
RESISTANCE_CORRELATION = 0.5
#: Width [s] of the bins of thrust per command.
BIN_S = 10.0
#: Share of a bin's samples that must be airborne.
BIN_AIRBORNE = 0.8
#: Fewest bins (so fewest seconds of flight / BIN_S) for a trend.
MIN_BINS = 5
#: Mean speeds [m/s] of the first and last fifth further apart than this are said: forward
#: flight lifts more per command (translational lift) and changes the trend.
SPEED_APART_MPS = 1.0
#: Mean tilts [deg] of the first and last fifth further apart than this are said (the
#: sign of forward flight where the log has no velocity).
TILT_APART_DEG = 5.0
#: Below this height [m] the floor lifts too (ground effect).
NEAR_FLOOR_M = 1.5
#: Height bins [m] of the near-floor comparison, and the least airborne seconds a bin needs.
FLOOR_BINS_M = (0.0, 0.25, 0.5, 1.0, 1.5)
MIN_BIN_S = 1.0
#: Height [m] from which the floor no longer lifts (free air).
FREE_AIR_M = 2.0
#: ArduPilot's guide to its VIBE levels [m/s^2]: below the first acceptable, above the
#: second nearly always a problem for altitude and position hold.
VIBE_ACCEPTABLE_MPS2 = 30.0
VIBE_PROBLEM_MPS2 = 60.0


#: Thrust share [-] between the two spin directions past which the summary names a yaw trim.
TRIM_SHARE = 0.02


@dataclass(frozen=True)
class BatteryEvidence:
    """The battery and the thrust per command over a flight.

    Attributes
    ----------
    resistance_ohm : float or None
        Internal resistance of the pack and its wiring [ohm], or None when the log cannot
        show it (no current, too little change in current, no clear relation).
    correlation : float
        Correlation of the detrended voltage and current (NaN without a current).
    bin_t_s, bin_gain, bin_v, bin_speed_mps, bin_height_m, bin_tilt_deg : numpy.ndarray
        Per 10 s bin: mid time [s], specific thrust per unit of ``sum(u_lag^2)`` [m/s^2],
        mean voltage [V] (NaN without a voltage), horizontal speed [m/s] (0 without a
        velocity), height [m] (NaN without one), tilt [deg].
    height_source : str
        Where the heights came from.
    first, last : numpy.ndarray
        bool per bin: the first and the last fifth of the bins.
    """

    resistance_ohm: float | None
    correlation: float
    bin_t_s: np.ndarray
    bin_gain: np.ndarray
    bin_v: np.ndarray
    bin_speed_mps: np.ndarray
    bin_height_m: np.ndarray
    bin_tilt_deg: np.ndarray
    height_source: str
    first: np.ndarray
    last: np.ndarray

    @property
    def gain_change(self) -> float | None:
        """Measured change [-] of the thrust per command from the first to the last fifth
        (``-0.3`` for 30 % less), or None with fewer than :data:`MIN_BINS` bins."""
        if len(self.bin_gain) < MIN_BINS:
            return None
        return float(np.mean(self.bin_gain[self.last]) / np.mean(self.bin_gain[self.first]) - 1)

    def fifth_spans_s(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The time spans [s] of the first and of the last fifth's bins."""
        half = BIN_S / 2
        return (
            (float(self.bin_t_s[self.first][0] - half), float(self.bin_t_s[self.first][-1] + half)),
            (float(self.bin_t_s[self.last][0] - half), float(self.bin_t_s[self.last][-1] + half)),
        )


def battery_evidence(table: FlightTable, s: Samples, lagged: np.ndarray) -> BatteryEvidence:
    """Measure the pack's resistance and the thrust per command's trend.

    Parameters
    ----------
    table : FlightTable
    s : Samples
        The flight on the motor command's time base.
    lagged : numpy.ndarray
        ``(n, M)`` lagged squared motor commands of the identified model.

    Returns
    -------
    BatteryEvidence
    """
    resistance, corr = _resistance(table)
    dt = float(np.median(np.diff(s.t_s)))
    per_bin = max(1, round(BIN_S / dt))
    S = lagged.sum(axis=1)
    rows: list[tuple[float, ...]] = []
    for a in range(0, s.n - per_bin + 1, per_bin):
        sl = slice(a, a + per_bin)
        air = s.airborne[sl]
        if air.mean() < BIN_AIRBORNE:
            continue
        gain = float(np.mean(s.thrust_mps2[sl][air]) / np.mean(S[sl][air]))
        volt = float(np.mean(s.voltage_v[sl][air])) if s.voltage_v is not None else np.nan
        height = s.height_m[sl][air]
        rows.append(
            (
                float(np.mean(s.t_s[sl])),
                gain,
                volt,
                float(np.mean(s.speed_mps[sl][air])),
                float(np.nanmean(height)) if np.isfinite(height).any() else np.nan,
                float(np.mean(s.tilt_deg[sl][air])),
            )
        )
    cols = np.array(rows, float).reshape(-1, 6).T
    n = cols.shape[1]
    fifth = max(1, n // 5)
    idx = np.arange(n)
    return BatteryEvidence(
        resistance,
        corr,
        *cols,
        height_source=s.sources.get("height", "no height"),
        first=idx < fifth,
        last=idx >= n - fifth,
    )


def _resistance(table: FlightTable) -> tuple[float | None, float]:
    if "battery_v" not in table or "battery_a" not in table:
        return None, float("nan")
    v, a = table["battery_v"], table["battery_a"]
    t = v.t_s
    volt = np.asarray(v.values, float)
    amp = np.interp(t, a.t_s, np.asarray(a.values, float))
    ok = np.isfinite(volt) & np.isfinite(amp) & (volt > 0) & (amp >= 0)
    if ok.sum() < 20:
        return None, float("nan")
    t, volt, amp = t[ok], volt[ok], amp[ok]
    width = max(3, round(DETREND_S * v.rate_hz)) if np.isfinite(v.rate_hz) else 3
    dv = volt - uniform_filter1d(volt, width, mode="nearest")
    di = amp - uniform_filter1d(amp, width, mode="nearest")
    if np.std(di) < CURRENT_SPREAD_A:
        return None, float("nan")
    corr = float(np.corrcoef(dv, di)[0, 1])
    slope = float(np.dot(dv, di) / np.dot(di, di))
    if corr > -RESISTANCE_CORRELATION or slope >= 0:
        return None, corr
    return -slope, corr


def battery_lines(ev: BatteryEvidence, has_voltage: bool) -> list[str]:
    """The evidence in words: resistance, then the trend with its caveats."""
    out = []
    if ev.resistance_ohm is not None:
        out.append(
            f"Battery under load: the voltage drops {1000 * ev.resistance_ohm:.0f} mV per A "
            f"drawn (internal resistance of the pack and wiring about "
            f"{1000 * ev.resistance_ohm:.0f} mOhm; correlation {ev.correlation:.2f} of the "
            f"voltage's and the current's swings about their {DETREND_S:g} s means)."
        )
    if len(ev.bin_gain) < MIN_BINS:
        return out
    g0, g1 = float(np.mean(ev.bin_gain[ev.first])), float(np.mean(ev.bin_gain[ev.last]))
    change = 100 * (g1 / g0 - 1)
    text = (
        f"Thrust per command {'fell' if change < 0 else 'rose'} {abs(change):.1f} % from the "
        f"first to the last fifth of the analysed time ({g0:.3g} to {g1:.3g} m/s^2 per unit of "
        f"sum(u^2), {BIN_S:g} s means)"
    )
    if has_voltage and np.isfinite(ev.bin_v).all():
        v0, v1 = float(np.mean(ev.bin_v[ev.first])), float(np.mean(ev.bin_v[ev.last]))
        predicted = 100 * ((v1 / v0) ** 2 - 1)
        text += (
            f", while the voltage under load went from {v0:.2f} to {v1:.2f} V "
            f"(thrust going with (V/V0)^2 would change {predicted:+.1f} %)"
        )
    caveats = []
    s0, s1 = float(np.mean(ev.bin_speed_mps[ev.first])), float(np.mean(ev.bin_speed_mps[ev.last]))
    if abs(s1 - s0) > SPEED_APART_MPS:
        caveats.append(
            f"the vehicle flew at {s0:.1f} m/s in the first fifth and {s1:.1f} m/s in the "
            "last, and forward flight changes the thrust per command too"
        )
    a0, a1 = float(np.mean(ev.bin_tilt_deg[ev.first])), float(np.mean(ev.bin_tilt_deg[ev.last]))
    if abs(a1 - a0) > TILT_APART_DEG:
        caveats.append(
            f"it flew tilted {a0:.0f} deg in the first fifth and {a1:.0f} deg in the last "
            "(forward flight), which changes the thrust per command too"
        )
    h0, h1 = float(np.mean(ev.bin_height_m[ev.first])), float(np.mean(ev.bin_height_m[ev.last]))
    if np.isfinite([h0, h1]).all() and min(h0, h1) < NEAR_FLOOR_M < max(h0, h1):
        caveats.append(
            f"it flew at {h0:.1f} m in the first fifth and {h1:.1f} m in the last (from "
            f"{ev.height_source}), and the floor lifts more below about {NEAR_FLOOR_M:g} m"
        )
    out.append(text + (": but " + "; ".join(caveats) if caveats else "") + ".")
    return out


@dataclass(frozen=True)
class VibrationGuide:
    """A flight stack's own published levels for one vibration metric.

    Attributes
    ----------
    levels : tuple of float
        Its boundaries in the metric's unit, lowest first.
    words : tuple of str
        What the stack calls each band (one more than ``levels``).
    source : str
        Where the stack publishes them, in words.
    """

    levels: tuple[float, ...]
    words: tuple[str, ...]
    source: str

    def bands(self) -> str:
        """The bands in words: ``"green below 4.905, orange to 9.81, red above 9.81"``."""
        middle = [f"{w} to {v:g}" for w, v in zip(self.words[1:-1], self.levels[1:], strict=True)]
        first = f"{self.words[0]} below {self.levels[0]:g}"
        return ", ".join([first, *middle, f"{self.words[-1]} above {self.levels[-1]:g}"])

    def band(self, value: float) -> str:
        """The band ``value`` is in, in words: ``"in the green band"``."""
        return f"in the {self.words[int(np.searchsorted(self.levels, value, side='right'))]} band"


#: ArduPilot's "Measuring Vibration" page: VIBE below 30 m/s^2 normally acceptable, above
#: 30 possibly a problem, above 60 nearly always a problem for position or altitude hold.
ARDUPILOT_VIBE = VibrationGuide(
    (VIBE_ACCEPTABLE_MPS2, VIBE_PROBLEM_MPS2),
    ("acceptable", "possible problems", "problems nearly always"),
    "ArduPilot's Measuring Vibration guide, for altitude and position hold",
)
#: PX4's Flight Review (logs.px4.io) draws vehicle_imu_status.accel_vibration_metric (an
#: acceleration from PX4 1.13 on) on green below g/2, orange to g and red above [m/s^2].
PX4_ACCEL_VIBE = VibrationGuide(
    (4.905, 9.81), ("green", "orange", "red"), "PX4's Flight Review (logs.px4.io)"
)
#: Before that metric Flight Review drew the estimator's estimator_status.vibe[2] on green
#: below 0.02 m/s, orange to 0.04 and red above; PX4's EKF guide adds that too little data has
#: been gathered to give these metrics firm thresholds.
PX4_DELTA_VELOCITY_VIBE = VibrationGuide(
    (0.02, 0.04),
    ("green", "orange", "red"),
    "PX4's Flight Review (logs.px4.io; PX4's EKF guide gives no firm threshold)",
)
#: Axis names of the per-axis spread (body FRD).
AXES = ("x (forward)", "y (right)", "z (down)")


def _when_above(s_t: np.ndarray, values: np.ndarray, phases: Phases, limit: float) -> str:
    """When ``values`` sampled at ``s_t`` [s] were above ``limit`` while airborne: their
    seconds of the flight's airborne time, the longest run and the highest value's time."""
    # A sample stands for the airborne time to the next one: a sparse channel's gaps are
    # counted in the air, a touch-down between two of its samples is not.
    until = phases.airborne_until(s_t)
    dt = np.diff(until, append=phases.airborne_until(np.array([s_t[-1] + 1e-9]))[0])
    in_air = phases.airborne_at(s_t)
    over = (values > limit) & in_air
    peak = int(np.argmax(np.where(in_air, values, -np.inf)))
    highest = f"the highest, {values[peak]:.3g}, at {s_t[peak]:.1f} s"
    if not over.any():
        return f"never above {limit:g} while airborne ({highest})"
    ends = np.append(s_t[1:], s_t[-1])
    spans = [(s_t[a], ends[b - 1]) for a, b in runs(over)]
    a, b = max(spans, key=lambda r: r[1] - r[0])
    return (
        f"above {limit:g} for {float(np.sum(dt[over])):.0f} s of the {phases.airborne_s:.0f} s "
        f"airborne (longest {a:.1f}-{b:.1f} s; {highest})"
    )


def _guide(table: FlightTable, channel: str, source: str) -> VibrationGuide | None:
    """The stack's own levels for a vibration channel, where it publishes any."""
    if table.kind.startswith("ardupilot") and channel == "vibration_mps2":
        return ARDUPILOT_VIBE
    if table.kind == "px4-ulog" and channel == "vibration_mps2":
        return PX4_ACCEL_VIBE
    if (
        table.kind == "px4-ulog"
        and channel == "vibe_delta_velocity_mps"
        and source.startswith("estimator_status")
    ):
        return PX4_DELTA_VELOCITY_VIBE
    return None


def _axis_words(table: FlightTable, phases: Phases) -> str:
    """Which body axis vibrates most, from the per-axis spread, or that the log cannot say."""
    if "accel_spread_mps2" not in table:
        return "the metric is one number for the three axes, and the log has no per-axis spread"
    s = table["accel_spread_mps2"]
    per = np.asarray(s.values, float)[phases.airborne_at(s.t_s)]
    per = per[np.isfinite(per).all(axis=1)] if per.ndim == 2 else per[:0]
    if not len(per):
        return "the log's per-axis spread has no airborne samples"
    med = np.median(per, axis=0)
    k = int(np.argmax(med))
    listed = ", ".join(f"{a.split()[0]} {m:.3g}" for a, m in zip(AXES, med, strict=True))
    return f"most on {AXES[k]}: medians {listed} m/s^2 ({s.source})"


def vibration_lines(table: FlightTable, phases: Phases) -> list[str]:
    """The vibration levels and clipping while airborne (the located flight's
    :meth:`~quadgs.importers.phases.Phases.airborne_at`), each against its flight stack's own
    published levels where it has any (named with their source), with when it was above
    them and, where the log has a per-axis spread, which axis."""
    out: list[str] = []
    if not phases.airborne.any():
        return out
    metrics = (
        ("vibration_mps2", "Vibration", "m/s^2"),
        (
            "vibe_delta_velocity_mps",
            "The high-frequency delta-velocity vibration",
            "m/s",
        ),
    )
    axis_said = False
    for channel, what, unit in metrics:
        if channel not in table:
            continue
        s = table[channel]
        finite = np.isfinite(np.asarray(s.values, float))
        t_ok, all_vib = s.t_s[finite], np.asarray(s.values, float)[finite]
        in_air = phases.airborne_at(t_ok)
        if not in_air.any():
            continue
        vib = all_vib[in_air]
        median, top = float(np.median(vib)), float(np.percentile(vib, 99))
        text = (
            f"{what} (from {s.source}): median {median:.3g} {unit}, {top:.3g} at the 99th "
            "percentile, while airborne"
        )
        guide = _guide(table, channel, s.source)
        if guide is not None:
            text += (
                f"; {guide.source}: {guide.bands()} {unit}; the median is {guide.band(median)}, "
                + _when_above(t_ok, all_vib, phases, guide.levels[0])
            )
        if not axis_said:
            text += "; " + _axis_words(table, phases)
            axis_said = True
        out.append(text + ".")
    if "accel_clip" in table:
        s = table["accel_clip"]
        counts = np.asarray(s.values, float)
        inside = phases.airborne_at(s.t_s)
        if inside.any():
            # A running count: what it gained over each airborne stretch, from the count
            # last logged before it.
            rise = np.diff(counts, prepend=counts[0])
            clipped = int(np.nansum(np.maximum(rise, 0.0)[inside]))
            out.append(
                f"The accelerometer clipped {clipped} times while airborne (from {s.source})"
                + (
                    ": it hit its range limit, so the specific force there is wrong and "
                    "the estimator's height and attitude suffer."
                    if clipped > 0
                    else "."
                )
            )
    levels = []
    for channel, what, unit in (
        ("gyro_vibration_radps", "gyro vibration", "rad/s"),
        ("vibe_delta_angle_rad", "the high-frequency delta-angle vibration", "rad"),
    ):
        if channel in table:
            s = table[channel]
            vib = np.asarray(s.values, float)[phases.airborne_at(s.t_s)]
            vib = vib[np.isfinite(vib)]
            if vib.size:
                levels.append(
                    f"{what} (from {s.source}) median {np.median(vib):.3g} {unit}, "
                    f"{np.percentile(vib, 99):.3g} at the 99th percentile"
                )
    if levels:
        out.append("While airborne: " + "; ".join(levels) + " (no published level to judge by).")
    return out


def plot_battery(directory: Path, name: str, table: FlightTable, ev: BatteryEvidence) -> str | None:
    """Write ``battery.png``: voltage and current, their swings, thrust per command per bin;
    its path, or None when the log shows none of them."""
    if len(ev.bin_gain) < MIN_BINS and "battery_v" not in table:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8))
    ax = axes[0]
    if "battery_v" in table:
        v = table["battery_v"]
        ax.plot(v.t_s, v.values, lw=0.8, color="tab:blue")
        ax.set_ylabel("voltage [V]", color="tab:blue")
        if "battery_a" in table:
            a = table["battery_a"]
            twin = ax.twinx()
            twin.plot(a.t_s, a.values, lw=0.8, color="tab:red")
            twin.set_ylabel("current [A]", color="tab:red")
    ax.set_xlabel("time [s]")
    ax.set_title(f"{name}: the battery and the thrust per command")
    ax = axes[1]
    if "battery_v" in table and "battery_a" in table:
        v, a = table["battery_v"], table["battery_a"]
        width = max(3, round(DETREND_S * v.rate_hz)) if np.isfinite(v.rate_hz) else 3
        volt = np.asarray(v.values, float)
        amp = np.interp(v.t_s, a.t_s, np.asarray(a.values, float))
        dv = volt - uniform_filter1d(volt, width, mode="nearest")
        di = amp - uniform_filter1d(amp, width, mode="nearest")
        ax.plot(di, dv, ".", ms=3, alpha=0.5)
        if ev.resistance_ohm is not None:
            x = np.array([di.min(), di.max()])
            ax.plot(
                x,
                -ev.resistance_ohm * x,
                "k-",
                lw=1.2,
                label=f"{1000 * ev.resistance_ohm:.0f} mOhm",
            )
            ax.legend(fontsize=8)
    ax.set_xlabel(f"current about its {DETREND_S:g} s mean [A]")
    ax.set_ylabel("voltage about\nits mean [V]")
    ax = axes[2]
    if len(ev.bin_gain):
        ax.plot(ev.bin_t_s, ev.bin_gain, "o-", ms=4, label=f"measured ({BIN_S:g} s means)")
        if np.isfinite(ev.bin_v).all() and ev.first.any():
            g0 = float(np.mean(ev.bin_gain[ev.first]))
            v0 = float(np.mean(ev.bin_v[ev.first]))
            ax.plot(ev.bin_t_s, g0 * (ev.bin_v / v0) ** 2, "k--", lw=1, label="going with (V/V0)^2")
        ax.legend(fontsize=8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("specific thrust per\nsum(u^2) [m/s^2]")
    fig.tight_layout()
    out = directory / "battery.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return str(out)


def balance_lines(
    geometry: Geometry | None,
    lagged: np.ndarray,
    airborne: np.ndarray,
    rpm: np.ndarray | None = None,
    mean_tilt_deg: float = 0.0,
) -> list[str]:
    """Where the motors' thrust shares put the thrust centre, and how the two spin
    directions share the thrust: a centre of mass off the frame's centre, or a yaw trim,
    rather than one weak motor.

    The shares are each motor's mean ``u_lag^2`` over the mean of all (thrust goes with
    the command squared), the positions those of ``geometry`` in arm units; ``rpm``, each
    motor's mean measured speed [rpm], gives the same split from the speeds squared;
    ``mean_tilt_deg`` [deg] past :data:`FORWARD_TILT_DEG` gets the forward-flight caveat.
    """
    if geometry is None or not airborne.any() or lagged.shape[1] < 3:
        return []
    f = lagged[airborne].mean(axis=0)
    f = f / f.mean()
    forward, right = geometry.xy.T @ f / f.sum()
    ccw = geometry.yaw_sign > 0
    yaw = f[ccw].mean() / f[~ccw].mean() - 1 if ccw.any() and (~ccw).any() else 0.0
    place = (
        f"{100 * abs(forward):.1f} % of the arm {'ahead of' if forward > 0 else 'behind'} and "
        f"{100 * abs(right):.1f} % {'right' if right > 0 else 'left'} of the frame's centre"
    )
    text = (
        f"From the motors' shares of the thrust (mean command squared): the thrust centre, "
        f"where the centre of mass must sit, is {place}; the counter-clockwise rotors make "
        f"{100 * abs(yaw):.1f} % {'more' if yaw > 0 else 'less'} thrust than the clockwise "
        "ones"
    )
    if rpm is not None and len(rpm) == len(f) and np.isfinite(rpm).all():
        w = np.asarray(rpm, float) ** 2
        measured = w[ccw].mean() / w[~ccw].mean() - 1
        text += f" (the ESCs' speeds squared say {100 * abs(measured):.1f} % "
        text += f"{'more' if measured > 0 else 'less'})"
    if geometry.source.startswith("assumed"):
        text += f" (motor positions {geometry.source})"
    if mean_tilt_deg > FORWARD_TILT_DEG:
        text += (
            f"; the flight's mean tilt of {mean_tilt_deg:.0f} deg is forward flight, where "
            "the rotors' own aerodynamics shift the thrust centre too"
        )
    if abs(yaw) > TRIM_SHARE:
        harder = "counter-clockwise" if yaw > 0 else "clockwise"
        # The shares alone cannot tell a trim from one weak motor: both load a direction.
        text += (
            ": a yaw trim (motors mounted a little tilted, or a frame or payload that yaws "
            "the vehicle), which the controller holds by loading one spin direction, or a "
            f"weak {harder} motor (a weak_motor finding names it where the log shows one)"
        )
    return [text + "."]


def esc_lines(table: FlightTable, phases: Phases) -> list[str]:
    """Each ESC's mean speed and current while airborne (the located flight's), where the
    log has them."""
    parts = []
    for name, label, unit, fmt in (
        ("motor_rpm", "speed", "rpm", "{:.0f}"),
        ("motor_current_a", "current", "A", "{:.1f}"),
    ):
        if name not in table:
            continue
        s = table[name]
        values = np.asarray(s.values, float)[phases.airborne_at(s.t_s)]
        if values.ndim != 2 or not np.isfinite(values).any():
            continue
        mean = np.nanmean(values, axis=0)
        top = int(np.nanargmax(mean))
        listed = ", ".join(fmt.format(v) for v in mean)
        parts.append(
            f"{label} [{listed}] {unit} (motor {top + 1} "
            f"{100 * (mean[top] / np.nanmean(mean) - 1):+.1f} % over the mean)"
        )
    if not parts:
        return []
    return ["The ESCs measured, while airborne, in the log's numbering: " + "; ".join(parts) + "."]


@dataclass(frozen=True)
class FloorEvidence:
    """Thrust per command by height near the floor.

    Attributes
    ----------
    edges_m : numpy.ndarray
        Bin edges [m] below :data:`NEAR_FLOOR_M`.
    gain, seconds : numpy.ndarray
        Per bin: specific thrust per unit of ``sum(u_lag^2)`` [m/s^2] (NaN for too few
        samples) and its airborne seconds.
    free_gain : float
        The same at :data:`FREE_AIR_M` and up [m/s^2] (NaN for too few samples).
    free_seconds : float
    height_source : str
    """

    edges_m: np.ndarray
    gain: np.ndarray
    seconds: np.ndarray
    free_gain: float
    free_seconds: float
    height_source: str


def floor_evidence(s: Samples, lagged: np.ndarray) -> FloorEvidence | None:
    """Thrust per command in height bins near the floor against free air, or None when the
    flight has no height, never comes near the floor, or its specific thrust is the height
    differentiated twice (too noisy sample by sample)."""
    if not np.isfinite(s.height_m).any() or s.sources.get("specific force", "").startswith(
        "height differentiated"
    ):
        return None
    dt = float(np.median(np.diff(s.t_s)))
    S = lagged.sum(axis=1)
    air = s.airborne & np.isfinite(s.height_m)
    h = np.where(air, s.height_m, np.nan)
    edges = np.array(FLOOR_BINS_M)

    def gain(mask: np.ndarray) -> tuple[float, float]:
        seconds = float(mask.sum() * dt)
        if seconds < MIN_BIN_S:
            return np.nan, seconds
        return float(np.mean(s.thrust_mps2[mask]) / np.mean(S[mask])), seconds

    per_bin = [gain(air & (h >= a) & (h < b)) for a, b in pairwise(edges)]
    free, free_s = gain(air & (h >= FREE_AIR_M))
    if not np.isfinite([g for g, _ in per_bin]).any():
        return None
    return FloorEvidence(
        edges,
        np.array([g for g, _ in per_bin]),
        np.array([x for _, x in per_bin]),
        free,
        free_s,
        s.sources.get("height", "the height"),
    )


def floor_lines(ev: FloorEvidence | None) -> list[str]:
    """Near-floor thrust per command against free air, in words."""
    if ev is None:
        return []
    if not np.isfinite(ev.free_gain):
        return [
            f"Near the floor: the flight spends under {MIN_BIN_S:g} s at {FREE_AIR_M:g} m "
            "and up, so there is no free-air thrust per command to compare with."
        ]
    parts = [
        f"{100 * (g / ev.free_gain - 1):+.1f} % at {a:g}-{b:g} m ({x:.0f} s)"
        for a, b, g, x in zip(ev.edges_m[:-1], ev.edges_m[1:], ev.gain, ev.seconds, strict=True)
        if np.isfinite(g)
    ]
    changes = ev.gain[np.isfinite(ev.gain)] / ev.free_gain - 1.0
    # Only a gain over free air reads as ground effect: a log that lifts less low down
    # (robert_lefebvre_octo_PM.log, -2 to -5 %) shows none, and is not told it might.
    meaning = (
        "More lift per command low down is ground effect (a rotor one radius above the floor "
        "lifts about 7 % more)"
        if np.any(changes > 0)
        else "It lifts no more per command low down, so this shows no ground effect (a rotor "
        "one radius above the floor lifts about 7 % more)"
    )
    return [
        "Near the floor, thrust per command against free air (" + f"{FREE_AIR_M:g} m and up, "
        f"{ev.free_seconds:.0f} s; heights from {ev.height_source}): "
        + ", ".join(parts)
        + ". "
        + meaning
        + "; take-offs and landings also carry vertical acceleration and the controller's "
        "transients."
    ]


def plot_floor(
    directory: Path, name: str, s: Samples, lagged: np.ndarray, ev: FloorEvidence
) -> str:
    """Write ``floor.png``: thrust per command against height, with the bins; its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    S = lagged.sum(axis=1)
    air = s.airborne & np.isfinite(s.height_m) & (S > 0)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(s.height_m[air], s.thrust_mps2[air] / S[air], ".", ms=2, alpha=0.25, color="0.5")
    mids = 0.5 * (ev.edges_m[:-1] + ev.edges_m[1:])
    ax.plot(mids, ev.gain, "o-", color="tab:blue", label="near-floor bins")
    if np.isfinite(ev.free_gain):
        ax.axhline(ev.free_gain, color="k", ls="--", lw=1, label=f"{FREE_AIR_M:g} m and up")
    ax.set_ylim(*np.nanpercentile(s.thrust_mps2[air] / S[air], [2, 98]))
    ax.set_xlabel(f"height [m] ({ev.height_source})")
    ax.set_ylabel("specific thrust per\nsum(u^2) [m/s^2]")
    ax.set_title(f"{name}: thrust per command against height")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = directory / "floor.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return str(out)
