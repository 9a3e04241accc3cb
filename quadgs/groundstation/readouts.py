"""The dashboard's text blocks: state badges, link health, the numeric readout, recordings.

Pure functions of the station's status (no viser): each returns the HTML one ``add_html``
element shows, so a tab re-sends it only when the text changed.
"""

from __future__ import annotations

import html
import math

from quadgs.groundstation.control import describe_controller
from quadgs.groundstation.recorder import RecordingInfo
from quadgs.groundstation.state_text import armed_text, control_text
from quadgs.groundstation.station import StationStatus


def _badge(text: str, colour: str) -> str:
    return (
        f'<span style="display:inline-block;margin:2px 4px 2px 0;padding:3px 9px;'
        f"border-radius:12px;background:{colour};color:#fff;"
        f'font:600 13px system-ui,sans-serif">{html.escape(text)}</span>'
    )


def status_html(
    status: StationStatus, pilot: bool, holder: int | str | None, me: int | None = None
) -> str:
    """The state-at-a-glance block: link, armed, failsafe, landing cut, firmware, control.

    ``holder`` is the arbiter's holder (a tab id, a MAVLink ground station, or None); with
    ``me`` (this tab's id) the block says which tab or ground station flies, to this tab.
    """
    green, red, grey, amber, blue = "#2a9d3f", "#d7263d", "#8a8f98", "#e08e0b", "#3066be"
    link_colour = green if status.link_state == "UP" else red
    badges = [_badge(f"link {status.link_state.lower()}", link_colour)]
    armed, kind = armed_text(status)
    badges.append(_badge(armed, red if kind == "armed" else grey))
    if status.failsafe:
        badges.append(_badge("FAILSAFE", amber))
    if status.landing_cut:
        badges.append(_badge("landing cut", amber))
    if status.kill_latched:
        badges.append(_badge("KILL latched", red))
    badges.append(_badge(f"firmware {status.firmware}", blue))
    if not status.in_control:
        flier = "nobody" if status.control_holder is None else f"station {status.control_holder}"
        badges.append(_badge(f"watching: {flier} flies {status.vehicle_id}", grey))
    elif me is not None:
        badges.append(_badge(control_text(me, holder), green if pilot else grey))
    elif pilot:
        badges.append(_badge("you fly", green))
    elif holder is not None:
        badges.append(_badge(f"watching: {describe_controller(holder)} flies", grey))
    else:
        badges.append(_badge("nobody flies", grey))
    age = status.last_line_age_s
    age_text = "no telemetry yet" if age is None else f"last line {age * 1e3:.0f} ms ago"
    if status.kill_pending:
        kill_text = " · KILL re-sending until the motors stop"
    elif status.kill_confirmed:
        kill_text = " · motors stopped"
    else:
        kill_text = ""
    return (
        f'<div>{"".join(badges)}</div><div style="font:12px system-ui,sans-serif;color:#555">'
        f"{html.escape(age_text)}{html.escape(kill_text)}</div>"
    )


def flown_html(status: StationStatus) -> str:
    """The vehicle this page flies, large, and which station controls it.

    ``data-flown`` is the vehicle id and ``data-control`` one of ``this`` (this station holds
    it, or nothing arbitrates), ``other`` (another station holds it) or ``nobody``.
    """
    holder = status.control_holder
    if status.in_control:
        kind = "this"
        who = "this station flies it" + ("" if status.station is None else f" ({status.station})")
    elif holder is not None:
        kind, who = "other", f"station {holder} flies it: this station watches"
    else:
        kind, who = "nobody", "nobody flies it: Take control to fly it"
    vid = html.escape(status.vehicle_id)
    return (
        f'<div data-flown="{vid}" data-control="{kind}" style="margin:2px 0 4px">'
        f'<span style="font:700 24px system-ui,sans-serif">{vid}</span> '
        f'<span style="font:13px system-ui,sans-serif;color:#555">{html.escape(who)}</span></div>'
    )


def link_html(status: StationStatus) -> str:
    """Link health: bytes per second, baud use, time since the last line, rejected lines."""
    rows = [
        ("received", f"{status.rx_Bps:.0f} B/s"),
        ("sent", f"{status.tx_Bps:.0f} B/s"),
        (
            "baud use",
            "no serial limit"
            if status.baud_use is None
            else f"{status.baud_use:.0%} of {status.baud} baud",
        ),
        (
            "last good line",
            "never" if status.last_line_age_s is None else f"{status.last_line_age_s:.2f} s ago",
        ),
        ("telemetry lines", f"{status.lines}"),
        ("could not send", f"{status.unsent_bytes} B"),
        ("profile", status.profile or "unknown"),
    ]
    rejected = {k: v for k, v in status.rejected.items() if v}
    rows.append(
        ("rejected", ", ".join(f"{k} {v}" for k, v in rejected.items()) if rejected else "none")
    )
    cells = "".join(
        f'<tr><td style="color:#666;padding:1px 8px 1px 0">{html.escape(k)}</td>'
        f"<td>{html.escape(v)}</td></tr>"
        for k, v in rows
    )
    return f'<table style="font:13px system-ui,sans-serif">{cells}</table>'


def readout_html(latest: dict[str, float], wall_offset_s: float | None) -> str:
    """The newest row in numbers, above the plots.

    ``data-rx`` carries the row's receive time as wall-clock seconds (live only), so a page
    script can tell how old what it shows is.
    """
    z = latest.get("z", math.nan)
    if not math.isfinite(z):
        return '<div id="quadgs-readout" style="font:13px system-ui">no telemetry yet</div>'

    def num(name: str, fmt: str, scale: float = 1.0) -> str:
        value = latest.get(name, math.nan)
        return "–" if not math.isfinite(value) else format(value * scale, fmt)

    deg = 180 / math.pi
    rx = latest.get("rx_s", math.nan)
    rx_attr = (
        f' data-rx="{rx + wall_offset_s:.4f}"'
        if wall_offset_s is not None and math.isfinite(rx)
        else ""
    )
    pwm = " ".join(num(f"pwm{i}", ".0f") for i in range(1, 5))
    north = latest.get("true_x", math.nan)
    position = (
        f' · true position <span id="quadgs-position">N {num("true_x", "+.2f")} '
        f"E {num('true_y', '+.2f')}</span> m"
        if math.isfinite(north)
        else ""
    )
    return (
        f'<div id="quadgs-readout"{rx_attr} style="font:13px ui-monospace,monospace">'
        f'height <b id="quadgs-z">{num("z", ".2f")}</b> m (ref {num("z_ref", ".2f")}) · '
        f"climb {num('w', '+.2f', -1.0)} m/s · roll {num('phi', '+.1f', deg)}° · "
        f"pitch {num('theta', '+.1f', deg)}°<br>PWM {pwm} us · armed {num('armed', '.0f')}"
        f"{position}</div>"
    )


def recordings_html(items: list[RecordingInfo]) -> str:
    """The recordings list, newest first, with lengths (and why a file cannot be read)."""
    if not items:
        return '<div style="font:13px system-ui;color:#666">No recordings yet.</div>'

    def length(i: RecordingInfo) -> str:
        if i.problem is not None:
            return html.escape(i.problem)
        return "?" if math.isnan(i.length_s) else f"{i.length_s:.1f} s"

    rows = "".join(
        f"<tr><td>{html.escape(i.path.name)}{' (recording)' if i.active else ''}</td>"
        f'<td style="text-align:right;padding-left:8px">{length(i)}</td></tr>'
        for i in items[:20]
    )
    return f'<table style="font:13px system-ui,sans-serif">{rows}</table>'
