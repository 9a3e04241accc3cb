"""PNG plots of an analysis (matplotlib, Agg): residuals against time with the flight phases,
against each finding's conditioning variable before and after, and the closed-loop replay."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from quadgs.analyzer.flight import REGIMES, Flight, runs
from quadgs.analyzer.locate import VARIABLE_UNITS, WINDOW_MEANING, WINDOW_UNITS, Windows, binned
from quadgs.analyzer.model import Basis, Channel

if TYPE_CHECKING:
    from quadgs.analyzer.evidence import Evidence
    from quadgs.analyzer.replay import ClosedLoop
    from quadgs.analyzer.result import AnalysisResult, Finding

PHASE_COLOURS = ("#dddddd", "#ffe0b2", "#c8e6c9", "#bbdefb", "#f8bbd0", "#d1c4e9")


def _phases(ax: object, flight: Flight) -> None:
    for k, name in enumerate(REGIMES):
        first = True
        for a, b in runs(flight.regime == k):
            ax.axvspan(  # type: ignore[attr-defined]
                flight.t_s[a],
                flight.t_s[b - 1],
                color=PHASE_COLOURS[k],
                alpha=0.5,
                lw=0,
                label=name if first else None,
            )
            first = False


def write_report(
    out_dir: Path,
    flight: Flight,
    basis: Basis,
    result: AnalysisResult,
    before: dict[str, Windows],
    after: dict[str, Windows],
    variables: dict[str, np.ndarray],
    sims: ClosedLoop | None,
    fitted: dict[str, np.ndarray] | None = None,
    evidence: Sequence[Evidence | None] = (),
) -> list[str]:
    """Write the plots into ``out_dir``; returns the file names written.

    The closed-loop replay (``closed_loop.png``, the headline) comes first; each finding
    ``k`` with held-out ``evidence[k - 1]`` gets ``evidence{k}_{effect}_{channel}.png``: the
    residual it removes on held-out time, before and after, against time and against the
    finding's conditioning variable.

    ``fitted`` is the accepted model's contribution per channel (channel units, at the
    channel's samples): a finding on a channel without 1 s windows (the rest readings, the
    take-off's compass channels, the x/y accelerometers) is drawn as that channel's
    residual against time with the fit over it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    files: list[str] = []

    names = list(before)
    if names:
        fig, axes = plt.subplots(len(names), 1, figsize=(11, 2.0 * len(names) + 1), sharex=True)
        axes = np.atleast_1d(axes)
        for ax, name in zip(axes, names, strict=True):
            _phases(ax, flight)
            for wins, label, colour in ((before, "nominal", "C3"), (after, "with findings", "C0")):
                w = wins.get(name)
                if w is None or not len(w.value):
                    continue
                mid = 0.5 * (w.t_start + w.t_end)
                ax.errorbar(
                    mid, w.value, yerr=w.se, fmt=".", ms=3, lw=0.5, color=colour, label=label
                )
            ax.axhline(0, color="k", lw=0.5)
            ax.set_ylabel(f"{name}\n[{WINDOW_UNITS[name]}]")
        axes[0].legend(loc="upper right", fontsize=7, ncol=4)
        axes[0].set_title(f"{flight.name}: residual per 1 s window (recording minus model)")
        axes[-1].set_xlabel("time [s]")
        fig.tight_layout()
        path = out_dir / "residual_vs_time.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path.name)

    for k, (finding, ev) in enumerate(zip(result.findings, evidence, strict=False)):
        if ev is not None:
            files.append(_evidence_plot(out_dir, k, finding, ev, variables, basis))

    for k, finding in enumerate(result.findings):
        name, var = finding.channel, finding.variable
        if name not in before and name in basis.channels:
            files.append(_channel_plot(out_dir, k, finding, basis.channels[name], fitted or {}))
            continue
        if name not in before or var not in variables:
            continue
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
        for wins, label, colour in ((before, "nominal", "C3"), (after, "with findings", "C0")):
            x, m, s = binned(wins[name], variables[var])
            ax.errorbar(x, m, yerr=s, fmt="o-", color=colour, label=label, ms=4)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel(f"{var} [{VARIABLE_UNITS[var]}]")
        ax.set_ylabel(f"{WINDOW_MEANING[name]} residual [{WINDOW_UNITS[name]}]")
        ax.set_title(f"{finding.effect} {finding.variant}".strip())
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = out_dir / f"finding{k + 1}_{finding.effect}_{name}_vs_{var.replace(' ', '_')}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path.name)

    if sims is not None:
        # The headline figure: first in the list.
        files.insert(0, _closed_loop_plot(out_dir, flight, sims))
    return files


def evidence_title(
    k: int,
    effect: str,
    channel: str,
    rms: tuple[float, float],
    unit: str,
    windows: bool,
    two_panels: bool,
) -> str:
    """The title of finding ``k``'s evidence figure: what it removes, with the RMS before
    and after [``unit``] of what is drawn, said as such (of the 1 s windows, where drawn,
    which is not the samples' RMS the finding's text gives). On two lines for one panel:
    one line is wider than the figure."""
    of = "of its 1 s windows " if windows else ""
    sep = " " if two_panels else "\n"
    return (
        f"finding {k + 1}, {effect}:{sep}the {channel} residual it removes on held-out time "
        f"(RMS {of}{rms[0]:.3g} -> {rms[1]:.3g} {unit})"
    )


def _evidence_plot(
    out_dir: Path,
    k: int,
    finding: Finding,
    ev: Evidence,
    variables: dict[str, np.ndarray],
    basis: Basis,
) -> str:
    """A finding's held-out residual before and after it, against time and its variable."""
    import matplotlib.pyplot as plt

    unit = basis.channels[ev.channel].unit
    rms_before, rms_after = ev.rms()
    var = finding.variable
    by_var = ev.has_windows and var in variables
    fig, axes = plt.subplots(1, 2 if by_var else 1, figsize=(12 if by_var else 7, 4.2))
    axes = np.atleast_1d(axes)
    ax = axes[0]
    _phases(ax, basis.flight)
    pairs = (("before: without this finding", "C3"), ("after: with it", "C0"))
    if ev.has_windows:
        for wins, (label, colour) in zip((ev.windows_before, ev.windows_after), pairs, strict=True):
            mid = 0.5 * (wins.t_start + wins.t_end)
            ax.errorbar(
                mid, wins.value, yerr=wins.se, fmt=".", ms=3, lw=0.5, color=colour, label=label
            )
        ax.set_ylabel(
            f"{WINDOW_MEANING[ev.channel]} residual, 1 s windows [{WINDOW_UNITS[ev.channel]}]"
        )
        rms_unit = WINDOW_UNITS[ev.channel]
    else:
        for v, (label, colour) in zip((ev.before, ev.after), pairs, strict=True):
            ax.plot(ev.t_s, v, ".", ms=2, color=colour, label=label)
        ax.set_ylabel(f"{ev.channel} residual [{unit}]")
        rms_unit = unit
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("time [s]")
    handles, labels = ax.get_legend_handles_labels()
    keep = [j for j, lab in enumerate(labels) if lab not in REGIMES]
    shade = [j for j, lab in enumerate(labels) if lab in REGIMES]
    ax.add_artist(ax.legend([handles[j] for j in keep], [labels[j] for j in keep], fontsize=7))
    # The shading is the flight's regimes: named under the plot, so it is not guessed at.
    ax.legend(
        [handles[j] for j in shade],
        [labels[j] for j in shade],
        fontsize=7,
        ncol=len(shade) or 1,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.14),
        frameon=False,
    )
    if by_var:
        for wins, (label, colour) in zip((ev.windows_before, ev.windows_after), pairs, strict=True):
            x, m, s = binned(wins, variables[var])  # type: ignore[arg-type]
            axes[1].errorbar(x, m, yerr=s, fmt="o-", color=colour, label=label, ms=4)
        axes[1].axhline(0, color="k", lw=0.5)
        axes[1].set_xlabel(f"{var} [{VARIABLE_UNITS[var]}]")
        axes[1].set_title(f"against {var}, binned", fontsize=9)
    effect = f"{finding.effect} {finding.variant}".strip()
    fig.suptitle(
        evidence_title(
            k, effect, ev.channel, (rms_before, rms_after), rms_unit, ev.has_windows, by_var
        ),
        fontsize=10,
    )
    fig.tight_layout()
    path = out_dir / f"evidence{k + 1}_{finding.effect}_{ev.channel}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path.name


def _closed_loop_plot(out_dir: Path, flight: Flight, sims: ClosedLoop) -> str:
    """The recorded setpoints flown by the nominal and the calibrated twin, against the
    recording: height, roll, pitch and mean PWM, each twin's RMS difference in its label."""
    import matplotlib.pyplot as plt

    from quadgs.analyzer.replay import TRACES

    panels = [*TRACES, "pwm"]
    fig, axes = plt.subplots(len(panels), 1, figsize=(11, 2.2 * len(panels) + 0.6), sharex=True)
    twins = (("nominal twin", sims.nominal, "C3"), ("calibrated twin", sims.corrected, "C0"))
    for ax, key in zip(axes, panels, strict=True):
        _phases(ax, flight)
        ax.plot(sims.t_s, sims.recorded[key], "k", lw=0.9, label="recording")
        for label, sim, colour in twins:
            if sim is None:
                continue
            if key in TRACES:
                label += f" (RMS {sims.rms(sim, key):.3g} {TRACES[key][1]})"
            ax.plot(sims.t_s, sim[key], colour, lw=0.8, label=label)
        what, unit = TRACES[key][:2] if key in TRACES else ("mean PWM", "us")
        ax.set_ylabel(f"{what} [{unit}]")
        if key == "pwm" and flight.airborne.any():
            lo, hi = np.percentile(sims.recorded[key][flight.airborne], [0.5, 99.5])
            ax.set_ylim(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo))
        handles, labels = ax.get_legend_handles_labels()
        keep = [k for k, lab in enumerate(labels) if lab not in REGIMES]
        ax.legend(
            [handles[k] for k in keep], [labels[k] for k in keep], fontsize=7, loc="upper right"
        )
    effects = ", ".join(sims.effects) or "no findings: the calibrated twin is the nominal one"
    axes[0].set_title(
        f"{flight.name}: closed-loop replay of the recorded setpoints\n{effects}", fontsize=9
    )
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    path = out_dir / "closed_loop.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def _channel_plot(
    out_dir: Path, k: int, finding: Finding, channel: Channel, fitted: dict[str, np.ndarray]
) -> str:
    """One channel's residual (recording minus nominal) against time, with the fit."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.plot(channel.t_s, channel.y, ".", ms=2, color="C3", label="recording minus nominal")
    fit = fitted.get(channel.name)
    if fit is not None:
        order = np.argsort(channel.t_s)
        ax.plot(
            channel.t_s[order],
            np.broadcast_to(fit, channel.y.shape)[order],
            "C0",
            lw=1.2,
            label="the finding's fit",
        )
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{channel.name} residual [{channel.unit}]")
    effect = f"{finding.effect} {finding.variant}".strip()
    ax.set_title(f"{effect}: {channel.name}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out_dir / f"finding{k + 1}_{finding.effect}_{channel.name}_vs_time.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name
