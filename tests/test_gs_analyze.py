"""The Analyze panel's controller without a browser: a real simulated flight analysed in the
child process, a second request refused while it runs, bad files named in one line, and the
panel's widgets (on a real viser server) filled with the verdict, findings and plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import viser

from quadgs.analyzer.scenarios import commands_for
from quadgs.effects import parse_effects
from quadgs.groundstation.analyze_panel import (
    NO_RECORDING,
    AnalysisRunner,
    AnalyzePanel,
    finding_markdown,
    load_image,
    report_dir_for,
    verdict_markdown,
)
from quadgs.groundstation.recorder import FlightRecorder
from quadgs.simulator.batch import simulate
from tests.gs_support import free_port
from tests.sim_support import PAYLOAD_HOVER_S, payload_hover

DURATION_S = PAYLOAD_HOVER_S
TIMEOUT_S = 60.0


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """The recorder's directory with a payload flight in it."""
    folder = tmp_path_factory.mktemp("recordings")
    commands = commands_for(payload_hover, DURATION_S)
    flight = simulate(
        commands, DURATION_S, seed=5, effects=parse_effects(["mass:delta_kg=0.08"]), truth=True
    )
    flight.write_recording(folder / "payload.csv")
    return folder


@pytest.fixture
def runner():
    r = AnalysisRunner()
    yield r
    r.close()


@pytest.fixture
def server():
    s = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield s
    s.stop()


def test_the_panel_analyses_a_payload_flight_in_the_background(flights, runner, server):
    recorder = FlightRecorder(flights, {})
    panel = AnalyzePanel(server.gui, runner, recorder)
    assert "pick a recording" in panel.request()
    panel.refresh(["payload.csv"])
    assert tuple(panel.pick.options) == (NO_RECORDING, "payload.csv")
    panel.pick.value = "payload.csv"
    assert panel.request() == ""
    assert runner.busy
    panel.refresh(["payload.csv"])
    assert panel.progress.visible and "Analysing **payload.csv**" in panel.status.content
    assert "already analysing payload.csv" in panel.request()
    assert "already analysing" in panel.message.content
    snap = runner.wait(TIMEOUT_S)
    assert snap.state == "done", snap.error
    assert snap.report_dir == str(flights / "analysis" / "payload")

    data = snap.result
    assert data["verdict"] == ["mass"]
    finding = data["findings"][0]
    assert finding["parameters"]["delta_kg"] == pytest.approx(0.08, rel=0.2)
    text = finding_markdown(1, finding)
    assert "delta_kg = " in text and "±" in text
    assert f"z {finding['fit_before']['z']:.4g} → {finding['fit_after']['z']:.4g}" in text
    assert finding["fit_after"]["z"] < finding["fit_before"]["z"]
    assert "the nominal model lacks 1 effect: mass" in verdict_markdown(snap)
    assert "mass" in data["summary"]
    assert len(data["report_files"]) >= 2
    for path in data["report_files"]:
        image = load_image(path)
        assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
        assert image.shape[1] <= 900 and image.std() > 10  # a plot, not a blank page
    # The recordings list is unchanged by the report folder beside it.
    assert [i.path.name for i in recorder.recordings()] == ["payload.csv"]

    panel.refresh(["payload.csv"])
    assert not panel.progress.visible and panel.status.content.startswith("Done in")
    assert panel.message.content == ""  # the refusal went with the analysis it refused
    assert "Verdict: the nominal model lacks 1 effect: mass" in panel.verdict.content
    assert panel.report_panel is not None and panel.report_panel.visible
    texts = [h.content for h in panel._result_handles if hasattr(h, "content")]
    assert any(f"delta_kg = {finding['parameters']['delta_kg']:.4g}" in t for t in texts)
    images = [h for h in panel._result_handles if isinstance(h, viser.GuiImageHandle)]
    assert len(images) == len(data["report_files"])
    # The headline replay first; the finding's held-out evidence right under the finding.
    names = [Path(p).name for p in data["report_files"]]
    assert names[0] == "closed_loop.png" and "evidence1_mass_z.png" in names
    kinds = [h.label for h in images]
    handles = panel._result_handles
    at = next(k for k, h in enumerate(handles) if "delta_kg = " in getattr(h, "content", ""))
    assert isinstance(handles[at + 1], viser.GuiImageHandle)
    assert handles[at + 1].label == "evidence1 mass z"
    assert kinds[0] == "closed loop"
    # The analysis says what it was made against (for --calibration).
    assert data["firmware"] == "v2" and data["vehicle"] == "sim" and data["model_id"]
    # A typed path wins over the list.
    panel.path.value = str(flights / "missing.csv")
    assert "no such file" in panel.request()
    panel.toggle_report()
    assert not panel.report_panel.visible
    # A tab opened afterwards shows the verdict; its report waits behind the button.
    late = AnalyzePanel(server.gui, runner, recorder)
    late.refresh(["payload.csv"])
    assert "lacks 1 effect: mass" in late.verdict.content and not late.report_panel.visible
    late.toggle_report()
    assert late.report_panel.visible


def test_a_file_outside_the_recorder_reports_into_a_temporary_folder(flights, runner, tmp_path):
    recorder = FlightRecorder(flights, {})
    report = report_dir_for(tmp_path / "other.csv", recorder, runner)
    assert report.parent == runner.scratch_dir() and report.name.startswith("other-")
    runner.close()
    assert not report.parent.exists()


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("time,height\n1,2\n", "quadrec"),
        (None, "line"),  # a real recording cut mid-line and with a non-number
    ],
)
def test_a_bad_file_fails_with_one_line(flights, runner, tmp_path, content, expected):
    bad = tmp_path / "bad.csv"
    if content is None:
        lines = (flights / "payload.csv").read_text().splitlines()
        header_end = next(k for k, line in enumerate(lines) if not line.startswith("#")) + 1
        row = lines[header_end + 40].split(",")
        row[3] = "abc"
        lines[header_end + 40] = ",".join(row)
        content = "\n".join(lines[: header_end + 200]) + "\n" + lines[header_end + 200][:7]
    bad.write_text(content)
    assert runner.start(bad, tmp_path / "report") == ""
    snap = runner.wait(TIMEOUT_S)
    assert snap.state == "failed"
    assert expected in snap.error and "bad.csv" in snap.error
    assert "\n" not in snap.error and "Traceback" not in snap.error
    assert snap.result is None


def test_a_missing_file_is_refused_at_once(runner, tmp_path):
    assert runner.start(tmp_path / "nope.csv", tmp_path) == f"{tmp_path / 'nope.csv'}: no such file"
    assert not runner.busy and runner.snapshot().state == "idle"


def test_an_analyzer_that_crashes_ends_in_one_line_and_the_runner_carries_on(flights, tmp_path):
    # A child that dies of SIGSEGV, as a fault in compiled code would end it.
    crash = tmp_path / "crashing-python"
    crash.write_text(
        "#!/bin/sh\necho 'Fatal Python error: Segmentation fault' >&2\nkill -SEGV $$\n"
    )
    crash.chmod(0o755)
    broken = AnalysisRunner(python=str(crash))
    try:
        assert broken.start(flights / "payload.csv", tmp_path / "report") == ""
        snap = broken.wait(TIMEOUT_S)
        assert snap.state == "failed"
        assert snap.error == (
            "the analyzer was stopped (signal 11) (Fatal Python error: Segmentation fault)"
        )
        assert not broken.busy  # the next analysis may start
    finally:
        broken.close()


def test_closing_the_dashboard_stops_a_running_analysis(flights, tmp_path):
    runner = AnalysisRunner()
    assert runner.start(flights / "payload.csv", tmp_path / "report") == ""
    runner.close()
    snap = runner.snapshot()
    assert snap.state == "failed" and "signal 15" in snap.error
    assert runner.start(flights / "payload.csv", tmp_path) == "the dashboard is closing"
