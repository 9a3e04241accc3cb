"""The dashboard's Fleet tab: every vehicle the station sees, the one to fly, and KILL ALL.

The table is rendered from :meth:`~quadgs.groundstation.fleet.Fleet.rows` by
:func:`fleet_html` (pure); the tab holds it, the vehicle picker with its "Fly this vehicle"
button and the KILL ALL button, whose handlers belong to the page
(:class:`~quadgs.groundstation.view.TabView`).
"""

from __future__ import annotations

import html
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import viser

from quadgs.groundstation.fleet import FleetRow

#: A row whose last downlink bytes are older than this [s] is shown as stale.
STALE_AFTER_S = 1.0


def _age(row: FleetRow) -> str:
    if row.link_age_s == float("inf"):
        return "no data"
    return f"{row.link_age_s:.1f} s"


def fleet_html(rows: Sequence[FleetRow], flown_id: str) -> str:
    """The fleet as an HTML table; ``flown_id`` is the vehicle this page flies."""
    if not rows:
        return "<p>No vehicle seen yet (their liveliness tokens reach this station).</p>"
    body = []
    for row in rows:
        stale = not row.alive or row.link_age_s > STALE_AFTER_S
        state = "gone" if not row.alive else ("stale" if stale else "live")
        armed = {True: "ARMED", False: "disarmed", None: "?"}[row.armed]
        style = ' style="color:#999"' if stale else ""
        mark = " ◀ this page" if row.vehicle_id == flown_id else ""
        body.append(
            f'<tr{style} data-vehicle="{html.escape(row.vehicle_id)}" data-state="{state}">'
            f"<td>{html.escape(row.vehicle_id)}{mark}</td><td>{html.escape(row.firmware)}</td>"
            f"<td>{armed}</td><td>{state}</td><td>{_age(row)}</td>"
            f"<td>{row.rate_hz:.0f} Hz</td><td>{html.escape(row.holder or '-')}</td></tr>"
        )
    head = (
        "<tr><th>vehicle</th><th>firmware</th><th>armed</th><th>link</th><th>age</th>"
        "<th>rate</th><th>flown by</th></tr>"
    )
    return f'<table style="font:12px ui-monospace,monospace">{head}{"".join(body)}</table>'


#: The picker's entry before any vehicle is listed.
NO_VEHICLE = "(none)"


def pick_options(rows: Sequence[FleetRow], flown_id: str) -> tuple[str, ...]:
    """The picker's choices: the flown vehicle first, then every other one listed alive."""
    others = [row.vehicle_id for row in rows if row.alive and row.vehicle_id != flown_id]
    return (flown_id, *others)


@dataclass
class FleetTab:
    """The Fleet tab's handles."""

    listing: viser.GuiHtmlHandle
    pick: viser.GuiDropdownHandle
    switch: viser.GuiButtonHandle
    kill_all: viser.GuiButtonHandle


def build_fleet_tab(
    gui,
    on_kill_all: Callable[[viser.GuiEvent], None],
    on_switch: Callable[[viser.GuiEvent], None],
) -> FleetTab:
    """The table, the vehicle picker and KILL ALL (which any tab may press, pilot or not)."""
    listing = gui.add_html("")
    pick = gui.add_dropdown("Vehicle", (NO_VEHICLE,))
    switch = gui.add_button("Fly this vehicle")
    switch.on_click(on_switch)
    gui.add_markdown(
        "Switching releases the vehicle flown now (its failsafe, or another station, takes "
        "over) and shows and records the chosen one; flying it needs control of it."
    )
    kill_all = gui.add_button("KILL ALL", color="red")
    kill_all.on_click(on_kill_all)
    gui.add_markdown("KILL ALL stops every vehicle listed, whichever station flies it.")
    return FleetTab(listing, pick, switch, kill_all)
