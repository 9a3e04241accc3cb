"""The page shows who controls when a MAVLink ground station takes over (real chromium).

The real ``quadgs --mavlink`` with its built-in vehicle, a pymavlink ground station and
Debian's headless chromium: the tab that flew is told, its sticks locked, and it can take
control back with its own button.
"""

from __future__ import annotations

import shutil

import pytest

from tests.gs_support import (
    CHROMIUM,
    launch_chromium,
    open_dashboard_page,
    press,
    slider,
    start_dashboard,
)
from tests.mavlink_support import Gcs, free_udp_port, wait_for

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason="needs Debian's chromium"),
]
playwright_api = pytest.importorskip("playwright.sync_api")


def test_the_page_names_the_ground_station_that_took_control():
    port = free_udp_port()
    gcs = Gcs(f"udpin:127.0.0.1:{port}", 255)
    dash = start_dashboard(["--mavlink", f"udpout:127.0.0.1:{port}"])
    try:
        with playwright_api.sync_playwright() as p:
            browser = launch_chromium(p)
            try:
                page = open_dashboard_page(browser, dash.url, size=(900, 600))
                page.get_by_text("you fly").wait_for(timeout=10_000)  # the first tab flies
                assert wait_for(lambda: "HEARTBEAT" in gcs.last, 10.0)
                # the explicit take-over: CHANGE_OPERATOR_CONTROL, control_request 0
                gcs.send(lambda mav: mav.change_operator_control_send(1, 0, 0, b""))
                page.get_by_text("MAVLink ground station 255 flies; you are tab").wait_for(
                    timeout=10_000
                )
                assert slider(page, "Height [m]").get_attribute("aria-disabled") == "true"
                press(page, "Take control")
                page.get_by_text("you fly").wait_for(timeout=10_000)
                assert wait_for(lambda: any("control taken by tab" in t for t in gcs.texts), 5)
            finally:
                browser.close()
    finally:
        gcs.close()
        assert dash.stop() == 0, "\n".join(dash.output)
