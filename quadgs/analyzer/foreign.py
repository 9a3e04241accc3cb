"""The analysis of a log imported from another flight stack, while no model of its vehicle
exists: import it, locate the flight (take-off, height holds, hovers, landing), say what the
log has and lacks, and what it shows at each hover.

The result is the same ``quadrec-analysis/1`` object as for a quadrec recording (no
mismatch windows, no findings), with the import in ``diagnostics["import"]``; the summary
says plainly that the vehicle has no model yet.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadgs.analyzer.core import AnalysisResult
from quadgs.importers.phases import Phases, locate_phases
from quadgs.importers.table import CHANNEL_SPECS, FlightTable

#: Channels whose mean at each hover the summary reports: name, label, format.
HOVER_MEANS: tuple[tuple[str, str, str], ...] = (
    ("collective_cmd", "collective command", "{:.3f}"),
    ("thrust_cmd_n", "thrust command", "{:.2f} N"),
    ("motor_cmd", "mean motor command", "{:.3f}"),
    ("battery_v", "battery", "{:.2f} V"),
    ("motor_rpm", "mean ESC speed", "{:.0f} rpm"),
)
NO_MODEL = (
    "no model for this vehicle yet: the analyzer's nominal model is the thesis quadrotor, so "
    "this log is imported and its flight located, but not compared with a model"
)


def hover_means(table: FlightTable, window: tuple[float, float]) -> dict[str, float]:
    """Mean of each :data:`HOVER_MEANS` channel the log has over ``window`` [s]."""
    out = {}
    for name, _, _ in HOVER_MEANS:
        if name in table:
            values = table[name].between(*window).astype(float)
            if values.size and np.isfinite(values).any():
                out[name] = float(np.nanmean(values))
    return out


@dataclass
class ForeignAnalysis(AnalysisResult):
    """:class:`AnalysisResult` of an imported log, with its import and flight phases."""

    table: FlightTable | None = None
    phases: Phases | None = None
    hover: list[dict[str, object]] = field(default_factory=list)

    def summary(self) -> str:
        """What the log is, where it flies, what it has and lacks; no verdict."""
        table, ph = self.table, self.phases
        assert table is not None and ph is not None
        lo, hi = table.span_s
        lines = [
            f"{self.recording}: {table.kind} log, {hi - lo:.1f} s, t = 0 at {table.time_origin}."
        ]
        v = table.vehicle
        facts = [
            f"{table.motor_count} motors" if table.motor_count else None,
            v.frame,
            f"{v.mass_kg:g} kg" if v.mass_kg is not None else None,
        ]
        lines.append("Vehicle: " + (", ".join(f for f in facts if f) or "the log does not say"))
        if not ph.height_source:
            lines.append("The log has no height: the flight cannot be located.")
        else:
            takeoff = (
                "before the log starts" if ph.takeoff_s is None else f"at {ph.takeoff_s:.1f} s"
            )
            landing = "after the log ends" if ph.landing_s is None else f"at {ph.landing_s:.1f} s"
            lines.append(
                f"Flight (from {ph.height_source}): take-off {takeoff}, landing {landing}, "
                f"{self.airborne_s:.0f} s airborne."
            )
            for h in self.hover:
                means = "; ".join(str(x) for x in h["means_text"])  # type: ignore[union-attr]
                lines.append(f"{h['kind']} {h['t_start']:.1f}-{h['t_end']:.1f} s: {means or '-'}.")
        lines.append("Has: " + ", ".join(table.series))
        lines.append("Lacks: " + (", ".join(table.lacks) or "nothing"))
        lines += [f"Note: {w}" for w in self.read_warnings]
        lines.append(f"Verdict: {NO_MODEL}.")
        return "\n".join(lines)


def analyze_foreign(
    path: str | os.PathLike[str],
    report_dir: str | os.PathLike[str] | None = None,
    progress: Callable[[str, int, int], object] | None = None,
) -> ForeignAnalysis:
    """Import ``path`` and locate its flight.

    Parameters
    ----------
    path : str or path
        A log of another flight stack (any format :func:`quadgs.importers.detect.sniff`
        knows, plain or gzip).
    report_dir : str or path, optional
        Where to write ``flight.png`` (height, phases, collective command).
    progress : callable, optional
        ``progress(stage, done, total)``.

    Returns
    -------
    ForeignAnalysis

    Raises
    ------
    quadgs.importers.errors.LogImportError
        One line naming the file and what is wrong.
    """
    from quadgs.importers.detect import import_log

    if progress:
        progress("import", 0, 3)
    table = import_log(path)
    if progress:
        progress("locate", 1, 3)
    ph = locate_phases(table)
    windows = [("hover", w) for w in ph.hovers]
    windows += [
        ("height hold", w)
        for w in ph.levels
        if not any(a <= w[0] and w[1] <= b for _, (a, b) in windows)
    ]
    hover = []
    for kind, w in sorted(windows, key=lambda x: x[1][0]):
        means = hover_means(table, w)
        text = [f"{label} {fmt.format(means[n])}" for n, label, fmt in HOVER_MEANS if n in means]
        hover.append(
            {"kind": kind, "t_start": w[0], "t_end": w[1], "means": means, "means_text": text}
        )
    lacks = list(table.lacks)
    warnings = [*table.warnings]
    warnings.append("the log lacks " + ", ".join(lacks) if lacks else "the log lacks nothing")
    warnings.append(NO_MODEL)
    result = ForeignAnalysis(
        recording=Path(path).name,
        mismatches=[],
        findings=[],
        unexplained=[],
        diagnostics={"import": _import_json(table, ph, hover)},
        candidates=[],
        duration_s=table.span_s[1] - table.span_s[0],
        airborne_s=ph.airborne_s,
        notes=[],
        read_warnings=warnings,
        table=table,
        phases=ph,
        hover=hover,
    )
    if report_dir is not None:
        if progress:
            progress("report", 2, 3)
        result.report_files = [_plot(Path(report_dir), table, ph)]
    if progress:
        progress("done", 3, 3)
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
            "takeoff_s": ph.takeoff_s,
            "landing_s": ph.landing_s,
            "airborne_s": ph.airborne_s,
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
