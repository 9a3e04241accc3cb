"""A log imported from another flight stack, located and described: the flight (take-off,
height holds, hovers, landing), what the log has and lacks, and what it shows at each hover.

The analysis (:func:`quadgs.analyzer.core.analyze`) puts this description at the head of its
summary and in ``diagnostics["import"]``; when no vehicle can be identified from the log the
description is the whole result (:func:`unidentified`), with the reason in its warnings.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadgs.analyzer.result import AnalysisResult
from quadgs.importers.phases import END_S, REST_COMMAND, Phases, locate_phases, motor_command
from quadgs.importers.table import CHANNEL_SPECS, FlightTable

#: Channels whose mean at each hover the summary reports: name, label, format.
HOVER_MEANS: tuple[tuple[str, str, str], ...] = (
    ("collective_cmd", "collective command", "{:.3f}"),
    ("thrust_cmd_n", "thrust command", "{:.2f} N"),
    ("motor_cmd", "mean motor command", "{:.3f}"),
    ("battery_v", "battery", "{:.2f} V"),
    ("motor_rpm", "mean ESC speed", "{:.0f} rpm"),
)
#: A barometer this much [m] higher than the range finder at the log's end says the range
#: finder is out of its reach (more than a barometer drifts over a flight).
OUT_OF_REACH_M = 5.0
#: Data starting this late [s] on the log's clock get their time span said beside the
#: length, so that a landing "at 41.0 s" of a "40.0 s" log reads right.
SPAN_SAID_FROM_S = 0.5


def hover_means(table: FlightTable, window: tuple[float, float]) -> dict[str, float]:
    """Mean of each :data:`HOVER_MEANS` channel the log has over ``window`` [s]."""
    out = {}
    for name, _, _ in HOVER_MEANS:
        if name in table:
            values = table[name].between(*window).astype(float)
            if values.size and np.isfinite(values).any():
                out[name] = float(np.nanmean(values))
    return out


@dataclass(frozen=True)
class ImportedLog:
    """An imported log with its flight located: phases and the means at each hover.

    Attributes
    ----------
    table : FlightTable
    phases : Phases
    hover : list of dict
        Per hover or height hold: ``kind``, ``t_start``, ``t_end`` [s], ``means`` (channel
        -> mean) and ``means_text`` (the same in words).
    """

    table: FlightTable
    phases: Phases
    hover: list[dict[str, object]] = field(default_factory=list)

    def lines(self) -> list[str]:
        """What the log is, where it flies, what it has and lacks; no verdict."""
        table, ph = self.table, self.phases
        lo, hi = table.span_s
        # Where the data start late on the log's own clock (a ULog's header is written
        # seconds before the first topic), every time said below is on that clock: say so.
        span = f"{hi - lo:.1f} s"
        if lo >= SPAN_SAID_FROM_S:
            span += f" (t = {lo:.1f}-{hi:.1f} s)"
        lines = [f"{table.kind} log, {span}, t = 0 at {table.time_origin}."]
        v = table.vehicle
        facts = [
            f"{table.motor_count} motors" if table.motor_count else None,
            v.frame,
            f"{v.mass_kg:g} kg" if v.mass_kg is not None else None,
        ]
        lines.append("Vehicle: " + (", ".join(f for f in facts if f) or "the log does not say"))
        if not ph.height_source:
            lines.append(f"The flight cannot be located: {ph.no_height_reason}.")
        elif not ph.airborne.any():
            lines.append(f"Flight (from {ph.height_source}): never airborne.")
        else:
            takeoff = (
                "before the log starts" if ph.takeoff_s is None else f"at {ph.takeoff_s:.1f} s"
            )
            landing = f"at {ph.landing_s:.1f} s" if ph.landing_s is not None else self._log_end()
            flights = f"take-off {takeoff}, landing {landing}"
            if len(ph.flights) > 1:
                # Each flight its own take-off and landing: the first take-off and the last
                # landing alone hide the landings between (a helicopter landed for 85 s).
                parts = [f"take-off {takeoff}"]
                for (_, down), (up, _) in zip(ph.flights, ph.flights[1:], strict=False):
                    parts.append(f"landing at {down:.1f} s; take-off at {up:.1f} s")
                parts.append(f"landing {landing}")
                flights = f"{len(ph.flights)} flights: " + ", ".join(parts)
            lines.append(
                f"Flight (from {ph.height_source}): {flights}, {ph.airborne_s:.0f} s airborne."
            )
            if ph.height_note:
                lines.append(f"Height: {ph.height_note}.")
            for h in self.hover:
                means = "; ".join(str(x) for x in h["means_text"])  # type: ignore[union-attr]
                lines.append(f"{h['kind']} {h['t_start']:.1f}-{h['t_end']:.1f} s: {means or '-'}.")
        lines.append("Has: " + ", ".join(table.series))
        lines.append("Lacks: " + (", ".join(table.lacks) or "nothing"))
        return lines

    def _log_end(self) -> str:
        """Words for a log whose height never comes down: stopped in the air with the motors
        running, or a height that drifted while the motors stopped."""
        ph = self.phases
        last_m = float(ph.height_m[-1])
        command = motor_command(self.table)
        if command is not None and command[1][-1] <= REST_COMMAND:
            stopped = command[0][np.flatnonzero(command[1] > REST_COMMAND)[-1]]
            return (
                f"not seen in the height (it ends {last_m:.1f} m up by {ph.height_source}, but "
                f"the motors stop at {stopped:.1f} s: the height drifted)"
            )
        where = f"it stops {last_m:.1f} m up"
        table = self.table
        if ph.height_source == "height_range_m" and "height_baro_m" in table:
            # A range finder reads no further than its reach: high up it says less than
            # the barometer (a helicopter's sonar 3.8 m, its barometer 53 m, as it browned
            # out).
            baro = table["height_baro_m"]
            ok = np.isfinite(np.asarray(baro.values, float))
            t, h = baro.t_s[ok], np.asarray(baro.values, float)[ok]
            if len(h):
                above = float(h[-1] - np.median(h[t <= t[0] + END_S]))
                if above > last_m + OUT_OF_REACH_M:
                    where = (
                        f"it stops {above:.0f} m up by {baro.source} (the range finder, out "
                        f"of its reach, says {last_m:.1f} m)"
                    )
        return (
            f"after the log ends ({where} with the motors running: the logger lost power or "
            "was stopped in flight)"
        )

    def to_json(self) -> dict[str, object]:
        """``diagnostics["import"]``: the table's channels, the vehicle, the phases."""
        return _import_json(self.table, self.phases, self.hover)

    def plot(self, directory: str | os.PathLike[str]) -> str:
        """Write ``flight.png`` (height, phases, commands) into ``directory``; its path."""
        return _plot(Path(directory), self.table, self.phases)


def locate_import(table: FlightTable) -> ImportedLog:
    """Locate the flight of an imported table: take-off, height holds, hovers, landing.

    Parameters
    ----------
    table : FlightTable

    Returns
    -------
    ImportedLog
    """
    ph = locate_phases(table)
    windows = [("hover", w) for w in ph.hovers]
    windows += [
        ("height hold", w)
        for w in ph.levels
        if not any(a <= w[0] and w[1] <= b for _, (a, b) in windows)
    ]
    # A plane's, a rover's or a submarine's "collective" channel is its throttle (a
    # QuadPlane's VFR_HUD.throttle is the forward motor's); a helicopter's is its collective.
    other = table.vehicle.not_multirotor or ""
    labels = {"collective_cmd": "throttle"} if other and "helicopter" not in other else {}
    hover = []
    for kind, w in sorted(windows, key=lambda x: x[1][0]):
        means = hover_means(table, w)
        text = [
            f"{labels.get(n, label)} {fmt.format(means[n])}"
            for n, label, fmt in HOVER_MEANS
            if n in means
        ]
        hover.append(
            {"kind": kind, "t_start": w[0], "t_end": w[1], "means": means, "means_text": text}
        )
    return ImportedLog(table, ph, hover)


def unidentified(
    path: str | os.PathLike[str],
    log: ImportedLog,
    reason: str,
    report_dir: str | os.PathLike[str] | None = None,
) -> AnalysisResult:
    """The result for a log whose vehicle cannot be identified: the import and its located
    flight, no mismatch windows and no findings, the reason in the warnings."""
    table = log.table
    warnings = [*table.warnings]
    warnings.append(f"the vehicle could not be identified: {reason}")
    result = AnalysisResult(
        recording=Path(path).name,
        mismatches=[],
        findings=[],
        unexplained=[],
        diagnostics={"import": log.to_json()},
        candidates=[],
        duration_s=table.span_s[1] - table.span_s[0],
        airborne_s=log.phases.airborne_s,
        notes=[],
        read_warnings=warnings,
        context=log.lines(),
        no_model_reason="the vehicle could not be identified from the log",
    )
    if report_dir is not None:
        result.report_files = [log.plot(report_dir)]
    return result


def _import_json(table: FlightTable, ph: Phases, hover: list[dict[str, object]]) -> dict:
    v = table.vehicle
    return {
        "kind": table.kind,
        "time_origin": table.time_origin,
        "span_s": list(table.span_s),
        "vehicle": {
            "motor_count": table.motor_count,
            "frame": v.frame,
            "mass_kg": v.mass_kg,
            "inertia_kgm2": None if v.inertia_kgm2 is None else v.inertia_kgm2.tolist(),
            "facts_from": list(v.facts_from),
        },
        "channels": {
            name: {
                "unit": CHANNEL_SPECS[name].unit,
                "samples": len(s),
                "rate_hz": s.rate_hz,
                "source": s.source,
            }
            for name, s in table.series.items()
        },
        "lacks": list(table.lacks),
        "phases": {
            "height_source": ph.height_source,
            "no_height_reason": ph.no_height_reason,
            "height_note": ph.height_note,
            "takeoff_s": ph.takeoff_s,
            "landing_s": ph.landing_s,
            "airborne_s": ph.airborne_s,
            "flights": [list(f) for f in ph.flights],
            "hovers": [{k: h[k] for k in ("kind", "t_start", "t_end", "means")} for h in hover],
        },
        "events": [{"t_s": e.t_s, "text": e.text} for e in table.events],
    }


def _plot(directory: Path, table: FlightTable, ph: Phases) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(9, 5.5))
    axes[0].plot(ph.t_s, ph.height_m, lw=0.8)
    axes[0].set_ylabel(f"height [m]\n({ph.height_source})")
    for ax in axes:
        for a, b in ph.levels:
            ax.axvspan(a, b, color="tab:green", alpha=0.12)
        for a, b in ph.hovers:
            ax.axvspan(a, b, color="tab:green", alpha=0.25)
    # Each flight's take-off and landing, as the summary's Flight line gives them (none where
    # the log starts or ends in the air).
    lo, hi = (ph.t_s[0], ph.t_s[-1]) if len(ph.t_s) else (0.0, 0.0)
    for up, down in ph.flights:
        for x, label in ((up, "take-off"), (down, "landing")):
            if lo < x < hi:
                for ax in axes:
                    ax.axvline(x, color="k", ls="--", lw=0.8)
                axes[0].annotate(
                    f"{label} {x:.1f} s",
                    (x, 1.0),
                    xycoords=("data", "axes fraction"),
                    xytext=(3, -12),
                    textcoords="offset points",
                    fontsize=7,
                )
    if "collective_cmd" in table:
        s = table["collective_cmd"]
        axes[1].plot(s.t_s, s.values, lw=1.2, color="k", label="collective")
    if "motor_cmd" in table:
        s = table["motor_cmd"]
        for k in range(s.values.shape[1]):
            axes[1].plot(s.t_s, s.values[:, k], lw=0.6, label=f"motor {k + 1}")
    if axes[1].lines:
        axes[1].legend(loc="lower left", fontsize=7, ncol=5)
    axes[1].set_ylabel("command [0-1]")
    axes[1].set_xlabel("time [s]")
    axes[0].set_title(f"{Path(table.path).name}: height holds (light) and hovers (dark)")
    fig.tight_layout()
    out = directory / "flight.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return str(out)
