"""The page's pilot panel: gamepad status, live sticks, the on-screen stick and climb strip,
and the gamepad settings, all drawn and run by ``assets/pilot.js`` (see there and
:mod:`~quadgs.groundstation.pilot_socket`).

``add_html`` content runs no ``<script>``; an image's ``onerror`` does, so the script rides in
one (as the spring-back script in :mod:`~quadgs.groundstation.controls` does).
"""

from __future__ import annotations

import html
import json
import math
from functools import cache
from importlib.resources import files

from quadgs.groundstation.control import MAX_ANGLE_RAD
from quadgs.groundstation.controls import KILL_KEY
from quadgs.groundstation.gamepad import MAX_CLIMB_MPS
from quadgs.groundstation.pilot_socket import PATH

#: The panel's DOM id (the script fills it).
PANEL_ID = "quadgs-pilot"


@cache
def pilot_script() -> str:
    """The pilot script's source (``assets/pilot.js``)."""
    return files("quadgs.groundstation").joinpath("assets/pilot.js").read_text(encoding="utf-8")


def pilot_html(port: int, token: str) -> str:
    """The panel for one tab: its pilot-socket ``port`` and the tab's own ``token``."""
    config = {
        "port": port,
        "path": PATH,
        "token": token,
        "maxDeg": math.degrees(MAX_ANGLE_RAD),
        "maxClimb": MAX_CLIMB_MPS,
        "killEvent": {
            "key": KILL_KEY.key.lower(),
            "code": f"Key{KILL_KEY.key.upper()}",
            "bubbles": True,
        },
    }
    script = f"window.__quadgsPilotCfg={json.dumps(config)};\n{pilot_script()}"
    return (
        f'<div id="{PANEL_ID}"></div>'
        f'<img alt="" src="data:," style="display:none" onerror="{html.escape(script)}">'
    )
