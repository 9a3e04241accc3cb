"""Pure: what the page's instruments draw (artificial horizon, heading and altitude tapes).

The pilot script (``assets/pilot.js``) draws them on a canvas from the frames this module
makes, which the dashboard's pusher sends over the pilot socket with the plots (live or
replay alike).
"""

from __future__ import annotations

import math
from collections.abc import Mapping


def _finite(value: float | None) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _deg(value: float | None) -> float | None:
    value = _finite(value)
    return None if value is None else math.degrees(value)


def instrument_frame(latest: Mapping[str, float]) -> dict[str, float | None]:
    """The instruments' values from the newest telemetry row ``latest`` (``None``: unknown).

    Returns
    -------
    dict
        ``roll_deg``, ``pitch_deg`` (nose up positive), ``heading_deg`` (0 to 360, the
        estimate's yaw), ``height_m`` (estimate), ``height_ref_m`` (setpoint) and
        ``true_height_m`` (the simulated vehicle's truth, else ``None``).
    """
    heading = _deg(latest.get("psi"))
    return {
        "roll_deg": _deg(latest.get("phi")),
        "pitch_deg": _deg(latest.get("theta")),
        "heading_deg": None if heading is None else heading % 360.0,
        "height_m": _finite(latest.get("z")),
        "height_ref_m": _finite(latest.get("z_ref")),
        "true_height_m": _finite(latest.get("true_h")),
    }
