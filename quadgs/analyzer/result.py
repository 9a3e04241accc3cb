"""What an analysis found: :class:`Finding` and :class:`AnalysisResult` (RECORDING.md's JSON).

Apart from :mod:`quadgs.analyzer.core`, which makes them, so that the report, the foreign-log
analysis and the page read results without importing the machinery that computes them.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadgs.analyzer.nominal import IDENTIFIED

FORMAT = "quadrec-analysis/1"


@dataclass
class Finding:
    """One effect judged present."""

    effect: str
    variant: str
    parameters: dict[str, float]
    uncertainty: dict[str, float]
    explanation: str
    fit_before: dict[str, float]
    fit_after: dict[str, float]
    channel: str
    variable: str
    where: str
    tests: dict[str, float]
    indistinguishable_from: list[str]
    sim_effects: list[str]
    #: The experiments that would separate it from what it is tied with: ``separates``
    #: (two effect ids), ``reason``, ``set_down_heading_deg`` and ``script`` (the CMDS.csv
    #: written into the report directory, None without one).
    experiments: list[dict[str, object]] = field(default_factory=list)

    def to_json(self) -> dict[str, object]:
        """The finding as RECORDING.md's JSON object (plus a few extra keys)."""
        return {
            "effect": self.effect,
            "variant": self.variant,
            "parameters": {k: v for k, v in self.parameters.items() if not k.startswith("_")},
            "derived": {k[1:]: v for k, v in self.parameters.items() if k.startswith("_")},
            "uncertainty": {k: v for k, v in self.uncertainty.items() if not k.startswith("_")},
            "explanation": self.explanation,
            "fit_before": self.fit_before,
            "fit_after": self.fit_after,
            "channel": self.channel,
            "where": self.where,
            "tests": self.tests,
            "indistinguishable_from": self.indistinguishable_from,
            # the simulator's effect specs of the fit: how `quadgs export` flies it again
            "sim_effects": self.sim_effects,
            "experiments": self.experiments,
        }


@dataclass
class AnalysisResult:
    """What :func:`analyze` found.

    Attributes
    ----------
    recording : str
        The recording's file name.
    duration_s, airborne_s : float
        The recording's length and its time in the air [s]; for a log of another flight
        stack both are the located flight's (:mod:`quadgs.analyzer.foreign`: its span, and
        the time its height is past the source's margin), the one airborne time every line
        of the summary uses.
    mismatches : list of dict
        Channel, time window [s], regime and size of each significant disagreement with the
        nominal model.
    findings : list of Finding
        Effects judged present, most important first.
    unexplained : list of dict
        Residual structure the accepted model leaves (a nonparametric model still beats it).
    diagnostics : dict
        Per-channel residual tests (whiteness, cross-correlation with each motor's PWM,
        dependence on conditioning variables) before the fit.
    candidates : list of dict
        The first round of forward selection: every candidate's gain and verdict.
    read_warnings : list of str
        What was unusual about the file (no format line, a cut last line, missing ticks) or
        about its analysis (a candidate that could not be evaluated).
    """

    recording: str
    mismatches: list[dict[str, object]]
    findings: list[Finding]
    unexplained: list[dict[str, object]]
    diagnostics: dict[str, object]
    candidates: list[dict[str, object]]
    duration_s: float
    airborne_s: float
    notes: list[str] = field(default_factory=list)
    read_warnings: list[str] = field(default_factory=list)
    closed_loop: dict[str, object] = field(default_factory=dict)
    report_files: list[str] = field(default_factory=list)
    #: What the log is, for a log of another flight stack (its import, located): the
    #: summary's head.
    context: list[str] = field(default_factory=list)
    #: The nominal model the flight was compared with (:mod:`quadgs.analyzer.nominal`).
    nominal: object | None = None
    #: Why no nominal model could be had (a log too short or too still to identify its
    #: vehicle from): then nothing was compared and there is no verdict. "" otherwise.
    no_model_reason: str = ""
    #: For a log of another flight stack, the seconds of samples the identified model was
    #: fitted to and judged on, and what left the rest out: a part of the airborne time
    #: (``airborne_s``, the located flight's), never called airborne itself.
    analysed_s: float | None = None
    analysed_words: str = ""
    #: What this flight cannot measure, said as ties: ``effects`` (the effect's candidate
    #: label and what reads the same: another effect, the set-down heading, a true scale),
    #: ``reason`` (with the flight's numbers), ``name`` and ``set_down_heading_deg`` of the
    #: experiment that would measure it, ``script`` (its CMDS.csv in the report directory,
    #: None without one) and ``finding`` (the label of the finding that states it too, or
    #: None when only this entry does).
    ties: list[dict[str, object]] = field(default_factory=list)

    @property
    def verdict(self) -> list[str]:
        """Effect ids judged present, most important first, each once."""
        out: list[str] = []
        for f in self.findings:
            if f.effect not in out:
                out.append(f.effect)
        return out

    def to_json(self) -> dict[str, object]:
        """RECORDING.md's ``quadrec-analysis/1`` object."""
        return {
            "format": FORMAT,
            "recording": self.recording,
            "duration_s": round(self.duration_s, 2),
            "airborne_s": round(self.airborne_s, 2),
            "mismatches": self.mismatches,
            "findings": [f.to_json() for f in self.findings],
            "verdict": self.verdict,
            "unexplained": self.unexplained,
            "diagnostics": self.diagnostics,
            "candidates": self.candidates,
            "closed_loop": self.closed_loop,
            "notes": self.notes,
            "warnings": self.read_warnings,
            "report_files": self.report_files,
            "ties": self.ties,
            **({"no_model_reason": self.no_model_reason} if self.no_model_reason else {}),
            **({"analysed_s": round(self.analysed_s, 2)} if self.analysed_s is not None else {}),
        }

    def write_json(
        self, path: str | os.PathLike[str], extra: dict[str, object] | None = None
    ) -> None:
        """Write :meth:`to_json` to ``path``, with ``extra`` keys beside RECORDING.md's."""
        data = self.to_json()
        data.update(extra or {})
        Path(path).write_text(json.dumps(_clean(data), indent=2) + "\n")

    def summary(self) -> str:
        """Plain-language summary: one paragraph per finding, then what remains."""
        head = f"{self.recording}: {self.airborne_s:.0f} s airborne of {self.duration_s:.0f} s"
        if self.analysed_s is not None:
            head += f"; {self.analysed_s:.0f} s of samples analysed ({self.analysed_words})"
        lines = [
            head + ".",
            *self.context,
            *(f"Note: {w}" for w in self.read_warnings),
        ]
        if self.no_model_reason:
            lines.append(f"No verdict: {self.no_model_reason}, so nothing was compared.")
            return "\n".join(lines)
        model = "the nominal model"
        if getattr(self.nominal, "kind", "") == IDENTIFIED:
            model = "the identified model"
            lines += self.notes
        if self.mismatches:
            parts = [
                f"{m['channel']} {m['t_start']:.0f}-{m['t_end']:.0f} s ({m['regime']}, "
                f"{m['size']:.3g} {m['unit']})"
                for m in self.mismatches[:8]
            ]
            more = len(self.mismatches) - 8
            lines.append(
                f"Where the recording and {model} differ: "
                + "; ".join(parts)
                + (f"; and {more} more windows." if more > 0 else ".")
            )
        else:
            windowed = getattr(self.nominal, "main_channels", ())
            # The identified model's moment channels are per block, not windowed: a finding
            # can still show there.
            which = f"1 s window of {', '.join(windowed)}" if model != "the nominal model" else ""
            lines.append(f"No {which or 'time window'} differs significantly from {model}.")
        if not self.findings:
            verdict = f"Verdict: nothing significant is missing from {model}"
            if self.unexplained:
                verdict += " (but see the unexplained structure below)."
            elif self.mismatches:
                # The windows are significant, so "nothing missing" alone would contradict
                # the line above: say what was ruled out in them.
                verdict += (
                    " that the analyzer can name: no effect it tests explains the windows "
                    "above, and what is left in them depends on none of the flight's "
                    "conditions (height, time, energy drawn, speed, throttle, tilt, heading)."
                )
            else:
                verdict += "."
            lines.append(verdict)
        for f in self.findings:
            lines.append("")
            lines.append(f.explanation)
        for u in self.unexplained:
            lines.append("")
            lines.append(str(u["description"]))
        for tie in self.ties:
            if tie.get("finding"):
                continue  # its finding's paragraph says it
            label, other = tie["effects"]  # type: ignore[misc]
            script = f" (script: {tie['script']})" if tie.get("script") else ""
            lines.append("")
            lines.append(
                f"Not measured by this flight: {label}, tied with {other}: {tie['reason']}{script}."
            )
        cl = self.closed_loop
        if "nominal" in cl:
            nominal = cl["nominal"]
            text = (
                "Closed-loop replay of the recorded setpoints in the simulator: the nominal "
                f"model differs from the recording by {nominal['height_rms_difference_m']:.3f}"
                f" m RMS in height and {nominal['mean_pwm_difference_us']:+.1f} us in mean PWM"
            )
            if "corrected" in cl:
                text += (
                    f"; with the findings by {cl['corrected']['height_rms_difference_m']:.3f} m "
                    f"and {cl['corrected']['mean_pwm_difference_us']:+.1f} us"
                )
            lines.append("")
            lines.append(text + ".")
        if self.findings:
            lines.append("")
            lines.append("Verdict: " + ", ".join(self.verdict) + ".")
        return "\n".join(lines)


def _clean(obj: object) -> object:
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, float | np.floating):
        x = float(obj)
        return round(x, 8) if np.isfinite(x) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
