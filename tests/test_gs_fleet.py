"""The Fleet tab's table and the dashboard's Fleet on a real zenoh session (no browser)."""

from __future__ import annotations

import math

from quadgs.groundstation.fleet import FleetRow
from quadgs.groundstation.fleet_panel import fleet_html


def row(vid: str, alive: bool = True, age_s: float = 0.02, armed: bool | None = False):
    return FleetRow(vid, "v2", armed, alive, age_s, 50.0 if age_s < 1 else 0.0)


def test_the_table_marks_live_stale_gone_and_the_flown_vehicle():
    table = fleet_html(
        [
            row("a"),
            row("b", age_s=1.5),
            row("c", alive=False, age_s=math.inf),
            row("d", armed=True),
        ],
        flown_id="d",
    )
    assert 'data-vehicle="a" data-state="live"' in table
    assert 'data-vehicle="b" data-state="stale"' in table
    assert 'data-vehicle="c" data-state="gone"' in table and "no data" in table
    assert "d ◀ this page" in table and "ARMED" in table
    assert "a ◀" not in table
    assert "<th>flown by</th>" in table


def test_the_table_names_the_station_that_flies_each_vehicle():
    held = FleetRow("a", "v2", True, True, 0.02, 50.0, holder="lab-<2>")
    table = fleet_html([held, row("b")], flown_id="b")
    assert "<td>lab-&lt;2&gt;</td>" in table and "<td>-</td>" in table


def test_ids_are_escaped_and_an_empty_fleet_says_so():
    assert "&lt;x&gt;" in fleet_html([row("<x>")], flown_id="sim")
    assert "No vehicle seen yet" in fleet_html([], flown_id="sim")
