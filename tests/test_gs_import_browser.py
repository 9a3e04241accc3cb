"""An imported hardware log in the real dashboard in real headless chromium: the Record tab
lists a DataFlash binary log put in the recordings folder, replays it, scrubs to a time and
shows the height there; the Analyze tab analyses it against the vehicle identified from the log."""

from __future__ import annotations

import shutil
import time

import pytest
from import_support import HOVER_M, write_bin_flight

from quadgs.analyzer.core import analyze
from tests.gs_support import (
    CHROMIUM,
    launch_chromium,
    open_dashboard_page,
    press,
    slider,
    start_dashboard,
)

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason="needs Debian's chromium"),
]
playwright_api = pytest.importorskip("playwright.sync_api")

NAME = "apm_flight.bin"


def choose(page, label: str, option: str) -> None:
    """Pick ``option`` in the viser dropdown labelled ``label``."""
    target = page.locator("label", has_text=label).first.get_attribute("for")
    page.locator(f'[id="{target}"]').click()
    page.get_by_role("option", name=option, exact=True).dispatch_event("click")


def test_imported_log_replays_scrubs_and_analyses(tmp_path):
    record_dir = tmp_path / "recordings"
    record_dir.mkdir()
    write_bin_flight(record_dir / NAME)
    dash = start_dashboard(["--record", str(record_dir)])
    try:
        with playwright_api.sync_playwright() as p:
            browser = launch_chromium(p)
            page = open_dashboard_page(browser, dash.url)
            page.get_by_role("tab", name="Record").click()
            page.get_by_text(NAME).first.wait_for(timeout=10_000)
            choose(page, "Recording", NAME)
            time.sleep(0.3)  # the choice must reach the server before the press
            press(page, "Replay this recording")
            page.get_by_text(f"Replay of {NAME}").wait_for(timeout=10_000)
            press(page, "Play / pause")
            thumb = slider(page, "Replay time [s]")
            box = thumb.locator(
                "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]//input"
            ).last
            box.fill("12")
            box.press("Enter")
            page.wait_for_function(
                f"() => document.getElementById('quadgs-z')?.textContent.trim() === "
                f"'{HOVER_M:.2f}'",
                timeout=10_000,
            )
            box.fill("2")
            box.press("Enter")
            page.wait_for_function(
                "() => document.getElementById('quadgs-z')?.textContent.trim() === '0.00'",
                timeout=10_000,
            )
            page.get_by_role("tab", name="Analyze").click()
            choose(page, "File to analyze", NAME)
            time.sleep(0.3)
            press(page, "Analyze")
            page.get_by_text("identified from the log").first.wait_for(timeout=60_000)
            # The page says the analysis's own verdict on this synthetic flight.
            verdict = analyze(record_dir / NAME, closed_loop=False).verdict
            said_nothing = page.get_by_text("nothing significant is missing").count() > 0
            assert said_nothing == (not verdict)
            browser.close()
    finally:
        assert dash.stop() == 0, "\n".join(dash.output)
