"""The Analyze panel in real headless chromium against the real ``quadgs``: pick a recording,
press Analyze, a second press is refused while it runs, the verdict and the report's plots
appear, and the live readout keeps changing meanwhile."""

from __future__ import annotations

import shutil
import time

import pytest

from quadgs.analyzer.scenarios import commands_for
from quadgs.effects import parse_effects
from quadgs.simulator.batch import simulate
from tests.gs_support import (
    CHROMIUM,
    INPUT_GAP_S,
    launch_chromium,
    open_dashboard_page,
    press,
    start_dashboard,
)

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason="needs Debian's chromium"),
]
playwright_api = pytest.importorskip("playwright.sync_api")

DURATION_S = 20.0
VERDICT = "Verdict: the nominal model lacks 1 effect: mass."

#: Counts the live readout's updates and the longest gap between two of them [s].
UPDATES_SCRIPT = """() => {
    window.__updates = 0; window.__last = Date.now(); window.__gap = 0;
    const el = document.getElementById('quadgs-readout').parentElement;
    new MutationObserver(() => {
        const now = Date.now();
        window.__updates += 1;
        window.__gap = Math.max(window.__gap, (now - window.__last) / 1000);
        window.__last = now;
    }).observe(el, {subtree: true, childList: true, characterData: true, attributes: true});
}"""


def _schedule(t: float) -> tuple[float, float, float]:
    if t < 2.0 or t >= 18.0:
        return 0.0, 0.0, 0.0
    if 9.0 <= t < 11.0:
        return 0.1, 0.0, 0.45
    return 0.0, 0.0, 0.4


def choose(page, label: str, option: str) -> None:
    """Pick ``option`` in the viser dropdown labelled ``label`` (DOM clicks: Playwright's
    actionability waits cost about a second each at a few frames per second)."""
    target = page.locator("label", has_text=label).first.get_attribute("for")
    page.locator(f'[id="{target}"]').click()
    page.get_by_role("option", name=option, exact=True).dispatch_event("click")


def _counts(page) -> tuple[int, float]:
    return page.evaluate("[window.__updates, window.__gap]")


def test_analyze_panel_runs_a_recording_and_shows_the_verdict(tmp_path):
    record_dir = tmp_path / "recordings"
    record_dir.mkdir()
    commands = commands_for(_schedule, DURATION_S)
    simulate(
        commands, DURATION_S, seed=5, effects=parse_effects(["mass:delta_kg=0.08"]), truth=True
    ).write_recording(record_dir / "payload.csv")
    dash = start_dashboard(["--record", str(record_dir)])
    try:
        with playwright_api.sync_playwright() as p:
            browser = launch_chromium(p)
            page = open_dashboard_page(browser, dash.url)
            page.get_by_text("link up").wait_for(timeout=20_000)
            page.get_by_role("tab", name="Analyze").click()
            page.get_by_text("No analysis yet.").wait_for(timeout=5000)
            choose(page, "File to analyze", "payload.csv")
            time.sleep(INPUT_GAP_S)  # the click must not share viser's 50 ms input window
            page.evaluate(UPDATES_SCRIPT)
            started = time.monotonic()
            press(page, "Analyze")
            page.get_by_text("Analysing payload.csv").wait_for(timeout=10_000)
            time.sleep(INPUT_GAP_S)
            press(page, "Analyze")
            page.get_by_text("already analysing payload.csv").wait_for(timeout=5000)
            page.get_by_text(VERDICT).first.wait_for(timeout=60_000)
            busy_s = time.monotonic() - started
            busy_updates, longest_gap_s = _counts(page)
            page.get_by_text("Held-out residual RMS").first.wait_for()
            assert page.get_by_text("delta_kg = ").count() >= 1
            page.locator("img[src^='data:image'], img[src^='blob:']").first.wait_for(timeout=10_000)
            done = page.get_by_text("Done in").first.text_content()
            assert page.get_by_text(VERDICT).count() == 2  # in the tab and in the report
            page.get_by_role("tab", name="Analysis report").wait_for()
            page.evaluate(
                "() => document.querySelectorAll('.mantine-Notification-closeButton')"
                ".forEach(b => b.click())"
            )
            page.wait_for_function(  # the toasts animate out
                "() => !document.querySelector('.mantine-Notification-root')", timeout=5000
            )
            page.screenshot(path=str(tmp_path / "analyze.png"), full_page=True)
            print(
                f"\nreadout updates/s during the analysis {busy_updates / busy_s:.1f}"
                f" (longest gap {longest_gap_s:.2f} s); page: {done}"
            )
            # A page frozen by the analysis (holding the dashboard's GIL) would not redraw the
            # readout until the verdict. How smooth it stays (the longest gap) is a timing
            # figure, measured by benchmarks/bench_gs_analyze.py, not asserted here.
            assert busy_updates >= 3, f"the readout changed {busy_updates} times meanwhile"
            browser.close()
    finally:
        assert dash.stop() == 0, "\n".join(dash.output)
