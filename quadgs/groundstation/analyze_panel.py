"""The dashboard's Analyze panel: run the recording analyzer on a recording and show the result.

One :class:`AnalysisRunner` per dashboard runs at most one analysis at a time, in a child
process (:mod:`quadgs.groundstation.analyze_worker`) watched by a background thread: the analyzer's
numpy, numba and matplotlib work would otherwise hold the dashboard's GIL for long stretches
(the plots and the KILL path share that interpreter), and a crash in compiled code ends only
the child. Every tab gets an :class:`AnalyzePanel` that polls the runner at the dashboard's
text rate, so the result of an analysis started in one tab shows in all of them.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import viser

from quadgs.groundstation.recorder import FlightRecorder

#: Plots wider than this [px] are scaled down before they go to the browser.
MAX_IMAGE_WIDTH_PX = 900
#: Mismatch windows listed by name; the rest are counted.
MAX_MISMATCHES = 8
#: The analyzer child runs at this lower CPU priority (nice), so the station keeps its rate.
WORKER_NICE = 10
NO_RECORDING = "(none)"
_PACKAGE_ROOT = Path(__file__).resolve().parents[2]

INTRO = """\
Compares a recording with the nominal model, names the physics it lacks, fits it and shows
the fit improve on held-out data. Pick a recording (or type the path of any CSV on this
computer) and press **Analyze**. It runs in the background: flying and KILL are not affected.
"""


@dataclass(frozen=True)
class Snapshot:
    """What the runner is doing, for the panels.

    Attributes
    ----------
    state : str
        ``idle``, ``running``, ``done`` or ``failed``.
    recording : str
        The recording's path ("" when idle).
    stage : str
        The analyzer's current stage.
    done, total : int
        Steps done of ``total``.
    elapsed_s : float
        Wall time [s] of the running or finished analysis.
    result : dict or None
        The analysis (``quadrec-analysis/1`` plus ``summary``) when ``done``.
    report_dir : str
        Where its plots and JSON were written.
    error : str or None
        The one-line reason when ``failed``.
    generation : int
        Increments whenever an analysis starts or ends.
    """

    state: str = "idle"
    recording: str = ""
    stage: str = ""
    done: int = 0
    total: int = 0
    elapsed_s: float = 0.0
    result: dict[str, object] | None = None
    report_dir: str = ""
    error: str | None = None
    generation: int = 0


@dataclass
class _Run:
    recording: Path
    report_dir: Path
    started_s: float
    proc: subprocess.Popen | None = None
    stage: str = "starting the analyzer"
    done: int = 0
    total: int = 0
    messages: list[str] = field(default_factory=list)


class AnalysisRunner:
    """Runs one analysis at a time in a child process and keeps its latest outcome.

    Parameters
    ----------
    python : str
        The interpreter for the child (default: this one).
    """

    def __init__(self, python: str = sys.executable) -> None:
        self.python = python
        self._lock = threading.Lock()
        self._run: _Run | None = None
        self._snapshot = Snapshot()
        self._thread: threading.Thread | None = None
        self._closed = False
        self._scratch: tempfile.TemporaryDirectory | None = None

    def scratch_dir(self) -> Path:
        """A temporary directory for reports of files outside the recorder's directory."""
        with self._lock:
            if self._scratch is None:
                self._scratch = tempfile.TemporaryDirectory(prefix="quadgs-analysis-")
            return Path(self._scratch.name)

    def snapshot(self) -> Snapshot:
        """The current state (the running analysis' progress, or the last outcome)."""
        with self._lock:
            run = self._run
            if run is None:
                return self._snapshot
            return Snapshot(
                state="running",
                recording=str(run.recording),
                stage=run.stage,
                done=run.done,
                total=run.total,
                elapsed_s=time.monotonic() - run.started_s,
                report_dir=str(run.report_dir),
                generation=self._snapshot.generation,
            )

    @property
    def busy(self) -> bool:
        """An analysis is running."""
        with self._lock:
            return self._run is not None

    def start(self, recording: str | os.PathLike[str], report_dir: str | os.PathLike[str]) -> str:
        """Start analysing ``recording`` into ``report_dir``.

        Parameters
        ----------
        recording : str or path
            A quadrec/1 CSV file.
        report_dir : str or path
            Where the PNG plots and ``analysis.json`` go (created).

        Returns
        -------
        str
            "" when it started, else why not (one line: busy, no such file).
        """
        path = Path(recording).expanduser()
        with self._lock:
            if self._closed:
                return "the dashboard is closing"
            if self._run is not None:
                run = self._run
                pct = f", {100 * run.done // run.total} %" if run.total else ""
                return (
                    f"already analysing {run.recording.name} ({run.stage}{pct}); "
                    "one analysis at a time, wait for it to finish"
                )
            if not path.is_file():
                return f"{path}: no such file" if not path.exists() else f"{path}: not a file"
            run = _Run(path, Path(report_dir), time.monotonic())
            self._run = run
            self._snapshot = Snapshot(generation=self._snapshot.generation + 1)
            self._thread = threading.Thread(
                target=self._work, args=(run,), name="quadgs-analyze", daemon=True
            )
            self._thread.start()
        return ""

    def wait(self, timeout_s: float | None = None) -> Snapshot:
        """Block until the running analysis ends (for tests and scripts); the snapshot then."""
        thread = self._thread
        if thread is not None:
            thread.join(timeout_s)
        return self.snapshot()

    def close(self) -> None:
        """Stop a running analysis and remove the temporary reports."""
        with self._lock:
            self._closed = True
            run = self._run
        if run is not None and run.proc is not None and run.proc.poll() is None:
            run.proc.terminate()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        with self._lock:
            if self._scratch is not None:
                self._scratch.cleanup()
                self._scratch = None

    # -- the watcher thread ----------------------------------------------------------------

    def _work(self, run: _Run) -> None:
        result, error = None, None
        try:
            result, error = self._analyse(run)
        except OSError as failure:  # cannot start the child or write its directory
            error = f"cannot run the analyzer: {failure.strerror or failure}"
        elapsed = time.monotonic() - run.started_s
        with self._lock:
            self._snapshot = Snapshot(
                state="done" if error is None else "failed",
                recording=str(run.recording),
                stage=run.stage,
                done=run.done,
                total=run.total,
                elapsed_s=elapsed,
                result=result,
                report_dir=str(run.report_dir),
                error=error,
                generation=self._snapshot.generation + 1,
            )
            self._run = None

    def _analyse(self, run: _Run) -> tuple[dict[str, object] | None, str | None]:
        run.report_dir.mkdir(parents=True, exist_ok=True)
        out_json = run.report_dir / "analysis.json"
        out_json.unlink(missing_ok=True)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(_PACKAGE_ROOT), env.get("PYTHONPATH", "")) if p
        )
        env["MPLBACKEND"] = "Agg"
        cmd = [self.python, "-m", "quadgs.groundstation.analyze_worker"]
        with open(run.report_dir / "analyzer-stderr.txt", "w+") as stderr:
            proc = subprocess.Popen(
                [*cmd, str(run.recording), str(out_json), str(run.report_dir)],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=stderr,
                text=True,
                env=env,
                cwd=_PACKAGE_ROOT,
            )
            with self._lock:
                run.proc = proc
                closed = self._closed
            if closed:
                proc.terminate()
            # Already gone, or not allowed: it still runs, at normal priority.
            with contextlib.suppress(OSError):
                os.setpriority(os.PRIO_PROCESS, proc.pid, WORKER_NICE)
            error = self._follow(run, proc)
            code = proc.wait()
            stderr.seek(0)
            last = [line.strip() for line in stderr.read().splitlines() if line.strip()]
        if error is not None:
            return None, error
        if code != 0 or not out_json.is_file():
            why = f" ({last[-1]})" if last else ""
            if code < 0:
                return None, f"the analyzer was stopped (signal {-code}){why}"
            return None, f"the analyzer stopped unexpectedly (exit status {code}){why}"
        data = json.loads(out_json.read_text())
        data["report_files"] = [str(run.report_dir / name) for name in data.get("report_files", [])]
        return data, None

    def _follow(self, run: _Run, proc: subprocess.Popen) -> str | None:
        assert proc.stdout is not None
        error = None
        for line in proc.stdout:
            try:
                message = json.loads(line)
            except json.JSONDecodeError:
                continue  # a stray print from a library; the protocol lines are JSON
            if not isinstance(message, dict):
                continue
            if "progress" in message:
                stage, done, total = message["progress"]
                with self._lock:
                    run.stage, run.done, run.total = str(stage), int(done), int(total)
            elif "error" in message:
                error = str(message["error"])
        return error


def report_dir_for(path: Path, recorder: FlightRecorder | None, runner: AnalysisRunner) -> Path:
    """Where the report of ``path`` goes: beside the recorder's files, else a temporary place.

    A recording in the recorder's directory gets ``DIR/analysis/<name>/`` (kept with the
    flights); any other file gets a folder in the runner's temporary directory, so the
    station never writes next to a file it was only asked to read.
    """
    if recorder is not None and path.resolve().parent == recorder.directory.resolve():
        return recorder.directory / "analysis" / path.stem
    return runner.scratch_dir() / f"{path.stem}-{time.strftime('%H%M%S')}"


# -- text ----------------------------------------------------------------------------------


def _num(x: object) -> str:
    if isinstance(x, int | float) and math.isfinite(x):
        return f"{x:.4g}"
    return "n/a"


def verdict_markdown(snap: Snapshot) -> str:
    """The verdict in plain words, with what was analysed and how long it took."""
    data = snap.result or {}
    verdict = list(data.get("verdict", []))
    unexplained = data.get("unexplained", [])
    name = Path(snap.recording).name
    airborne_s = float(data.get("airborne_s") or 0.0)
    duration_s = float(data.get("duration_s") or 0.0)
    head = (
        f"Analysed **{name}** in {snap.elapsed_s:.1f} s: {airborne_s:.0f} s airborne of "
        f"{duration_s:.0f} s."
    )
    imported = (data.get("diagnostics") or {}).get("import")
    if imported:
        return f"{import_markdown(imported, data)}\n\n{head}"
    if verdict:
        n = len(verdict)
        what = (
            f"**Verdict: the nominal model lacks {n} effect{'s' if n > 1 else ''}: "
            f"{', '.join(verdict)}.**"
        )
    elif unexplained:
        what = (
            "**Verdict: no effect of the library explains the recording, but structure remains "
            "that the model does not explain (below).**"
        )
    else:
        what = "**Verdict: nothing significant is missing from the nominal model.**"
    return f"{what}\n\n{head}"


def _flight_line(phases: dict[str, object], at: Callable[[str, str], str]) -> str:
    """Where the imported flight is in the air, or why it cannot be located."""
    if not phases.get("height_source"):
        reason = phases.get("no_height_reason") or "the log has no height"
        return f"The flight cannot be located: {reason}."
    if not phases.get("airborne_s"):
        return f"Never airborne (height from {phases['height_source']})."
    return (
        f"Take-off {at('takeoff_s', 'before the log starts')}, landing "
        f"{at('landing_s', 'after the log ends')} (height from {phases['height_source']})."
    )


def import_markdown(imported: dict[str, object], data: dict[str, object] | None = None) -> str:
    """A log of another flight stack: the verdict against the vehicle identified from it (or
    that it could not be identified); where it flies, what it has and lacks."""
    phases = imported.get("phases") or {}
    vehicle = imported.get("vehicle") or {}

    def at(key: str, none: str) -> str:
        value = phases.get(key)  # type: ignore[union-attr]
        return none if value is None else f"at {float(value):.1f} s"

    facts = [
        f"{vehicle.get('motor_count')} motors" if vehicle.get("motor_count") else "",
        str(vehicle.get("frame") or ""),
        f"{vehicle.get('mass_kg')} kg" if vehicle.get("mass_kg") is not None else "",
    ]
    data = data or {}
    verdict = list(data.get("verdict", []))  # type: ignore[arg-type]
    if "identified" not in (data.get("diagnostics") or {}):  # type: ignore[operator]
        what = "**Verdict: the vehicle could not be identified from the log**"
    elif verdict:
        what = (
            "**Verdict against the vehicle identified from the log: its model lacks "
            f"{', '.join(verdict)}**"
        )
    else:
        what = (
            "**Verdict against the vehicle identified from the log: nothing significant is "
            "missing**"
        )
        windows = len(data.get("mismatches") or [])  # type: ignore[arg-type]
        if windows:
            what = what[:-2] + (
                f" that the analyzer can name: {windows} window{'s' if windows > 1 else ''} "
                "differ, but no effect it tests explains them and no flight condition "
                "orders them**"
            )
    lines = [
        f"{what} (imported "
        f"{imported.get('kind')} log; {', '.join(f for f in facts if f) or 'vehicle not stated'}).",
        _flight_line(phases, at),  # type: ignore[arg-type]
    ]
    for hover in phases.get("hovers", []):  # type: ignore[union-attr]
        means = ", ".join(f"{k} {_num(v)}" for k, v in hover["means"].items())
        lines.append(f"{hover['kind']} {hover['t_start']:.1f}-{hover['t_end']:.1f} s: {means}")
    lines.append("Lacks: " + (", ".join(imported.get("lacks", [])) or "nothing"))  # type: ignore[arg-type]
    return "\n\n".join(lines)


def finding_markdown(index: int, finding: dict[str, object]) -> str:
    """One finding: effect, what the analyzer says, parameters with uncertainty, held-out fit."""
    effect = finding.get("effect", "?")
    variant = finding.get("variant")
    title = f"**{index}. {effect}**" + (f" ({variant})" if variant else "")
    params = finding.get("parameters", {}) or {}
    unc = finding.get("uncertainty", {}) or {}
    fitted = []
    for key, value in params.items():
        if key == "motor":
            fitted.append(f"motor {value}")
            continue
        se = unc.get(key)
        fitted.append(
            f"{key} = {_num(value)} ± {_num(se)}" if se is not None else f"{key} = {_num(value)}"
        )
    before = finding.get("fit_before", {}) or {}
    after = finding.get("fit_after", {}) or {}
    fits = [
        f"{ch} {_num(before[ch])} → {_num(after[ch])}"
        for ch in before
        if ch in after and before[ch] is not None
    ]
    lines = [title, "", str(finding.get("explanation", "")).strip()]
    if fitted:
        lines += ["", "Fitted: " + "; ".join(fitted) + "."]
    if fits:
        lines += ["", "Held-out residual RMS, nominal → with this finding: " + "; ".join(fits)]
    tie = finding.get("indistinguishable_from") or []
    if tie:
        lines += ["", "This flight cannot tell it apart from: " + ", ".join(map(str, tie)) + "."]
    return "\n".join(lines)


def ties_markdown(ties: list[dict[str, object]]) -> str:
    """What the flight could not measure: the analysis's ties that no finding states ('' if
    none), each with the experiment script that would measure it."""
    own = [t for t in ties if not t.get("finding")]
    if not own:
        return ""
    lines = ["**Not measured by this flight:**", ""]
    for tie in own:
        label, other = tie.get("effects") or ("?", "?")  # type: ignore[misc]
        script = f" Experiment: `{tie['script']}`." if tie.get("script") else ""
        lines.append(f"- {label}, tied with {other}: {tie.get('reason', '')}.{script}")
    return "\n".join(lines)


def mismatches_markdown(mismatches: list[dict[str, object]]) -> str:
    """Where the recording and the nominal model differ."""
    if not mismatches:
        return "**Mismatches:** no time window differs significantly from the nominal model."
    parts = [
        f"{m.get('channel')} {_num(m.get('t_start'))}-{_num(m.get('t_end'))} s "
        f"({m.get('regime')}, {_num(m.get('size'))} {m.get('unit', '')})"
        for m in mismatches[:MAX_MISMATCHES]
    ]
    more = len(mismatches) - MAX_MISMATCHES
    tail = f"; and {more} more windows" if more > 0 else ""
    return "**Mismatches with the nominal model:** " + "; ".join(parts) + tail + "."


def unexplained_markdown(unexplained: list[dict[str, object]]) -> str:
    """Residual structure the accepted model leaves."""
    if not unexplained:
        return "**Unexplained structure:** none left after the findings."
    return "**Unexplained structure:**\n\n" + "\n\n".join(
        str(u.get("description", u)) for u in unexplained
    )


def load_image(path: str | os.PathLike[str]) -> np.ndarray:
    """A PNG as an RGB uint8 array [H, W, 3], scaled to at most :data:`MAX_IMAGE_WIDTH_PX`."""
    from PIL import Image

    with Image.open(path) as image:
        rgb = image.convert("RGB")
        if rgb.width > MAX_IMAGE_WIDTH_PX:
            height = round(rgb.height * MAX_IMAGE_WIDTH_PX / rgb.width)
            rgb = rgb.resize((MAX_IMAGE_WIDTH_PX, height), Image.Resampling.LANCZOS)
        return np.asarray(rgb)


def arrange_figures(
    files: list[str], n_findings: int
) -> tuple[list[str], list[list[str]], list[str]]:
    """The report's figures in reading order: the closed-loop replay (the headline), each
    finding's held-out evidence (``evidence{k}_...``, shown under finding k), the rest.

    Returns
    -------
    headline : list of str
    evidence : list of list of str
        One list per finding.
    others : list of str
    """
    headline = [f for f in files if Path(f).name == "closed_loop.png"]
    evidence: list[list[str]] = [[] for _ in range(n_findings)]
    others = []
    for f in files:
        name = Path(f).name
        k = name.removeprefix("evidence").split("_", 1)[0]
        if name.startswith("evidence") and k.isdigit() and 1 <= int(k) <= n_findings:
            evidence[int(k) - 1].append(f)
        elif f not in headline:
            others.append(f)
    return headline, evidence, others


def status_markdown(snap: Snapshot) -> str:
    """One line for the stage text under the progress bar."""
    name = Path(snap.recording).name
    if snap.state == "running":
        pct = f" ({100 * snap.done // snap.total} %)" if snap.total else ""
        return f"Analysing **{name}**: {snap.stage}{pct}, {snap.elapsed_s:.0f} s so far."
    if snap.state == "failed":
        return f"**Cannot analyse {name}:** {snap.error}"
    if snap.state == "done":
        return f"Done in {snap.elapsed_s:.1f} s. Plots and JSON: `{snap.report_dir}`"
    return "No analysis yet."


# -- the panel -----------------------------------------------------------------------------


class AnalyzePanel:
    """The Analyze tab's contents in one browser tab (build it inside the tab's context).

    The tab holds the picker, the button, progress and the verdict; the full report
    (findings, mismatches, unexplained structure, plots) opens in a floating panel of its own
    over the 3D view, wide enough to read the plots, which the user may move, dock or hide.

    Parameters
    ----------
    gui : viser GuiApi
        The tab's ``client.gui``.
    runner : AnalysisRunner
        The dashboard's runner, shared by all tabs.
    recorder : FlightRecorder or None
        Lists the station's recordings.
    """

    def __init__(
        self, gui: viser.GuiApi, runner: AnalysisRunner, recorder: FlightRecorder | None
    ) -> None:
        self.gui = gui
        self.runner = runner
        self.recorder = recorder
        self._shown: tuple[object, ...] | None = None
        self._generation = runner.snapshot().generation - 1
        self._result_handles: list[object] = []
        # The report pops up only in tabs that were open while it ran; a tab opened later
        # shows the verdict and keeps the report behind its button (not over the 3D view).
        self._watched = False
        self.report_panel: viser.PanelHandle | None = None
        self._report_tab = None
        gui.add_markdown(INTRO)
        self.pick = gui.add_dropdown("File to analyze", (NO_RECORDING,))
        self.path = gui.add_text("Or any CSV path", initial_value="")
        self.button = gui.add_button("Analyze", color="blue", icon=viser.Icon.CHART_DOTS)
        self.button.on_click(lambda event: self.request())
        self.progress = gui.add_progress_bar(0.0, visible=False, animated=True)
        self.status = gui.add_markdown("No analysis yet.")
        self.message = gui.add_markdown("")
        self.verdict = gui.add_markdown("")
        self.toggle = gui.add_button("Show / hide the report", visible=False)
        self.toggle.on_click(lambda event: self.toggle_report())

    def selected(self) -> Path | None:
        """The file the user asked for: the typed path, else the picked recording."""
        typed = self.path.value.strip()
        if typed:
            return Path(typed).expanduser()
        name = self.pick.value
        if name == NO_RECORDING or self.recorder is None:
            return None
        return self.recorder.directory / name

    def request(self) -> str:
        """The Analyze button: start the selected recording; the refusal's reason, or ""."""
        path = self.selected()
        if path is None:
            why = "pick a recording or type the path of a CSV file first"
        else:
            why = self.runner.start(path, report_dir_for(path, self.recorder, self.runner))
        self.message.content = f"⚠ {why}" if why else ""
        return why

    def toggle_report(self) -> None:
        """Show or hide the report panel."""
        if self.report_panel is not None:
            self.report_panel.visible = not self.report_panel.visible

    def refresh(self, recordings: list[str]) -> None:
        """Bring the list, progress and result up to date (the dashboard's text tick)."""
        options = (NO_RECORDING, *recordings)
        if tuple(self.pick.options) != options:
            self.pick.options = options
        snap = self.runner.snapshot()
        shown = (snap.state, snap.stage, snap.done, int(snap.elapsed_s), snap.generation)
        if shown == self._shown:
            return
        self._shown = shown
        running = snap.state == "running"
        self.progress.visible = running
        if running:
            self._watched = True
            self.progress.value = 100.0 * snap.done / snap.total if snap.total else 0.0
        self.status.content = status_markdown(snap)
        if snap.generation != self._generation:
            self._generation = snap.generation
            if not running:
                self.message.content = ""  # a refusal is stale once the analysis ended
            self._show_result(snap)

    def _show_result(self, snap: Snapshot) -> None:
        for handle in self._result_handles:
            handle.remove()
        self._result_handles = []
        data = snap.result
        self.verdict.content = "" if data is None else verdict_markdown(snap)
        self.toggle.visible = data is not None
        if data is None:
            if self.report_panel is not None:
                self.report_panel.visible = False
            return
        if self.report_panel is None:
            self.report_panel = self.gui.add_panel()
            self._report_tab = self.report_panel.add_tab("Analysis report", viser.Icon.CHART_DOTS)
            self.report_panel.float(x=12, y=12, width=660)
            self.report_panel.visible = False
        add = self._result_handles.append
        findings = data.get("findings", [])
        headline, evidence, others = arrange_figures(data.get("report_files", []), len(findings))
        with self._report_tab:
            add(self.gui.add_markdown(verdict_markdown(snap)))
            for path in headline:
                self._add_image(path)
            for k, finding in enumerate(findings, start=1):
                add(self.gui.add_markdown(finding_markdown(k, finding)))
                for path in evidence[k - 1]:
                    self._add_image(path)
            if ties := ties_markdown(data.get("ties", [])):
                add(self.gui.add_markdown(ties))
            add(self.gui.add_markdown(mismatches_markdown(data.get("mismatches", []))))
            add(self.gui.add_markdown(unexplained_markdown(data.get("unexplained", []))))
            for path in others:
                self._add_image(path)
            add(self.gui.add_markdown(f"Files: `{snap.report_dir}`"))
        if self._watched:
            self.report_panel.visible = True
        self._watched = False

    def _add_image(self, path: str) -> None:
        """One report figure in the report panel (a line saying why, if it cannot be read)."""
        try:
            image = load_image(path)
        except OSError as error:
            self._result_handles.append(self.gui.add_markdown(f"{Path(path).name}: {error}"))
            return
        label = Path(path).stem.replace("_", " ")
        self._result_handles.append(self.gui.add_image(image, label=label, format="png"))
