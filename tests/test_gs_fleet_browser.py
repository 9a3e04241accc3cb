"""Switching the vehicle a page flies from the Fleet tab, in Debian's chromium (issue 15).

Two routers joined over ``tls/`` on loopback (docs/fleet.md's layout), two simulated vehicles
on one and the real ``quadgs`` dashboard on the other, started on ``v0``. The page switches to
``v1``: the station releases ``v0``, claims ``v1`` and streams to it, and the page is built
again for ``v1``, its id shown large. Another station then takes ``v1`` over and the page says
it lost control. (A thesis-firmware vehicle would show a different page,
but it calibrates for 65 s before it sends a line.)
"""

from __future__ import annotations

import shutil
import threading
import time

import pytest

from quadgs.protocol.links import LinkState, ZenohLink
from quadgs.protocol.links.zenoh_tls import tls_settings
from quadgs.protocol.links.zenoh_trust import load_trust
from quadgs.simulator.service import VehicleService
from tests.conftest import free_tcp_port
from tests.gs_support import CHROMIUM, PAGE_WAIT_MS, open_dashboard_page, press, start_dashboard

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason="needs Debian's chromium"),
]
playwright_api = pytest.importorskip("playwright.sync_api")

#: Page text may take seconds on this shared machine (the text redraws at 5 Hz).
STATION = "bench-a"


def wait_until(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def choose(page, label: str, option: str) -> None:
    """Pick ``option`` in the viser dropdown labelled ``label``."""
    target = page.locator("label", has_text=label).first.get_attribute("for")
    page.locator(f'[id="{target}"]').click()
    page.get_by_role("option", name=option, exact=True).dispatch_event("click")


@pytest.fixture
def fleet(zenoh_sessions):
    """``(ground endpoint, {id: VehicleService})``: two vehicles behind two routers.

    The vehicles start on a thread of their own, so that the test can start the dashboard
    meanwhile (both take seconds on this machine); :func:`started` waits for them.
    """
    tls_settings(load_trust().users_file.parent, "router")
    air, ground = (f"tcp/127.0.0.1:{free_tcp_port()}" for _ in range(2))
    across = f"tls/127.0.0.1:{free_tcp_port()}"
    zenoh_sessions(listen=[air, across], mode="router", role="router")
    zenoh_sessions(listen=ground, connect=across, mode="router", role="router")
    vehicles = {vid: VehicleService(vid, listen=None, connect=air) for vid in ("v0", "v1")}
    starting = threading.Thread(target=lambda: [v.start() for v in vehicles.values()])
    starting.start()
    yield ground, vehicles, starting
    starting.join()
    for service in vehicles.values():
        service.stop()


@pytest.mark.timeout(120)
def test_the_fleet_tab_switches_the_vehicle_the_page_and_station_fly(browser, fleet):
    ground, vehicles, starting = fleet
    dash = start_dashboard(["--zenoh", ground, "--vehicle", "v0", "--station", STATION])
    page = intruder = None
    try:
        starting.join()
        page = open_dashboard_page(browser, dash.url)
        page.locator('[data-flown="v0"][data-control="this"]').wait_for(timeout=PAGE_WAIT_MS)
        assert wait_until(lambda: vehicles["v0"].control.holder == STATION, 10.0)
        page.get_by_role("tab", name="Fleet").click()
        page.locator('[data-vehicle="v1"][data-state="live"]').wait_for(timeout=PAGE_WAIT_MS)
        choose(page, "Vehicle", "v1")
        time.sleep(0.3)  # viser keeps only the last input of 50 ms: the pick, then the press
        press(page, "Fly this vehicle")

        # The page is built again for v1, its id shown large ...
        page.locator('[data-flown="v1"][data-control="this"]').wait_for(timeout=PAGE_WAIT_MS)
        assert page.locator("[data-flown]").count() == 1
        # ... v0 is let go (its failsafe or another station takes over) and v1 is flown.
        assert wait_until(lambda: vehicles["v0"].control.holder is None, 5.0)
        assert wait_until(lambda: vehicles["v1"].control.holder == STATION, 5.0)
        v0_bytes, v1_bytes = vehicles["v0"].uplink_bytes, vehicles["v1"].uplink_bytes
        assert wait_until(lambda: vehicles["v1"].uplink_bytes > v1_bytes + 30, 5.0)
        assert vehicles["v0"].uplink_bytes - v0_bytes < 30  # nothing but a late frame
        page.get_by_role("tab", name="Log").click()
        page.get_by_text("now flying vehicle v1 (v2)").first.wait_for(timeout=PAGE_WAIT_MS)

        # Another station takes v1 over, explicitly: this page says it lost control.
        intruder = ZenohLink(ground, "v1", station="intruder")
        intruder.open()
        assert intruder.wait_for_state(LinkState.UP, 10.0)
        assert intruder.claim(take=True).granted
        page.locator('[data-flown="v1"][data-control="other"]').wait_for(timeout=PAGE_WAIT_MS)
        page.get_by_text("Control lost").first.wait_for(timeout=PAGE_WAIT_MS)
        assert "station intruder flies it" in page.locator("[data-flown]").inner_text()
    finally:
        if intruder is not None:
            intruder.close()
        if page is not None:
            page.close()
        assert dash.stop() == 0, "\n".join(dash.output)
