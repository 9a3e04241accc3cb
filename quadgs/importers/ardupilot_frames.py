"""ArduCopter's motor layouts: where each motor of its numbering sits and which way it spins.

ArduCopter places motor ``i`` (1-based, the order of its servo outputs and of the RCOU/MOT
channels) at an angle from the nose, positive to the right, and gives it a spin direction;
the frame is chosen by ``FRAME_CLASS`` and ``FRAME_TYPE`` (3.5 on) or by ``FRAME`` with the
motor count (3.0-3.4). The angles and directions below are the ones ArduPilot documents for
the common frames (its motor-layout pages); the arm length is not a parameter, so the
positions are directions on a unit arm.

Convention of the flight table (:class:`quadgs.importers.table.VehicleFacts`): positions in
body FRD, spin +1 for a rotor turning clockwise seen from above.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

#: A rotor turning clockwise / counter-clockwise seen from above.
CW, CCW = 1, -1

#: FRAME_TYPE (and the old FRAME) numbers.
PLUS, X, Y6B = 0, 1, 10

#: (motor count, frame type) -> each motor's angle from the nose [deg, positive right] and
#: spin, in ArduCopter's motor numbering. Coaxial frames (octaquad, Y6) list the top and
#: bottom rotor of an arm at the same angle.
LAYOUTS: Mapping[tuple[str, int], tuple[tuple[float, int], ...]] = {
    ("quad", PLUS): ((90, CCW), (-90, CCW), (0, CW), (180, CW)),
    ("quad", X): ((45, CCW), (-135, CCW), (-45, CW), (135, CW)),
    ("hexa", PLUS): ((0, CW), (180, CCW), (-120, CW), (60, CCW), (-60, CCW), (120, CW)),
    ("hexa", X): ((90, CW), (-90, CCW), (-30, CW), (150, CCW), (30, CCW), (-150, CW)),
    ("octa", PLUS): (
        (0, CW),
        (180, CW),
        (45, CCW),
        (135, CCW),
        (-45, CCW),
        (-135, CCW),
        (-90, CW),
        (90, CW),
    ),
    ("octa", X): (
        (22.5, CW),
        (-157.5, CW),
        (67.5, CCW),
        (157.5, CCW),
        (-22.5, CCW),
        (-112.5, CCW),
        (-67.5, CW),
        (112.5, CW),
    ),
    ("octaquad", PLUS): (
        (0, CCW),
        (-90, CW),
        (180, CCW),
        (90, CW),
        (-90, CCW),
        (0, CW),
        (90, CCW),
        (180, CW),
    ),
    ("octaquad", X): (
        (45, CCW),
        (-45, CW),
        (-135, CCW),
        (135, CW),
        (-45, CCW),
        (45, CW),
        (135, CCW),
        (-135, CW),
    ),
    ("Y6", Y6B): ((-60, CW), (-60, CCW), (60, CW), (60, CCW), (180, CW), (180, CCW)),
}
#: FRAME_CLASS numbers of the layouts above (3.5 on).
CLASSES: Mapping[int, str] = {1: "quad", 2: "hexa", 3: "octa", 4: "octaquad", 5: "Y6"}
#: The class of the old FRAME parameter's frames (3.0-3.4), by motor count (an old log says
#: the count only through its MOT format).
CLASS_OF_COUNT: Mapping[int, str] = {4: "quad", 6: "hexa", 8: "octa"}
#: FRAME_TYPE in words.
TYPE_WORDS: Mapping[int, str] = {PLUS: "+", X: "X", Y6B: "Y6B"}


@dataclass(frozen=True)
class FrameGeometry:
    """One ArduCopter frame's motors in its own numbering.

    Attributes
    ----------
    position_m : numpy.ndarray
        ``(M, 3)`` motor directions in body FRD on a unit arm [m] (z = 0).
    spin : numpy.ndarray
        ``(M,)`` +1 clockwise seen from above, -1 counter-clockwise.
    words : str
        The frame and the parameters that chose it, for ``facts_from``.
    """

    position_m: np.ndarray
    spin: np.ndarray
    words: str


def frame_geometry(params: Mapping[str, float], motor_count: int | None) -> FrameGeometry | None:
    """The motor layout the log's parameters name, or None for a frame not tabled here.

    Parameters
    ----------
    params : mapping of str to float
        The log's parameters (``FRAME_CLASS`` and ``FRAME_TYPE``, or ``FRAME``).
    motor_count : int or None
        The log's motor count (from ``FRAME_CLASS`` or the MOT format); it must agree.

    Returns
    -------
    FrameGeometry or None
    """
    if "FRAME_CLASS" in params:
        cls = CLASSES.get(int(params["FRAME_CLASS"]))
        # ArduCopter's default FRAME_TYPE is X (a Y6 needs its type said: none is tabled).
        kind = int(params.get("FRAME_TYPE", X))
        how = f"FRAME_CLASS {int(params['FRAME_CLASS'])}, FRAME_TYPE {kind}"
    elif "FRAME" in params and motor_count is not None:
        kind = int(params["FRAME"])
        cls = "Y6" if kind == Y6B and motor_count == 6 else CLASS_OF_COUNT.get(motor_count)
        how = f"FRAME {kind} with {motor_count} motors"
    else:
        return None
    layout = LAYOUTS.get((cls or "", kind))
    if layout is None or (motor_count is not None and len(layout) != motor_count):
        return None
    angle = np.radians([a for a, _ in layout])
    position = np.stack([np.cos(angle), np.sin(angle), np.zeros(len(layout))], axis=1)
    spin = np.array([s for _, s in layout], dtype=float)
    words = (
        f"motor directions and spins: ArduCopter's {cls} {TYPE_WORDS[kind]} numbering ({how}; "
        "the arm length is not a parameter: positions on a unit arm"
        + (
            "; an octa-quad build logs the same FRAME, the octa is assumed)"
            if "FRAME_CLASS" not in params and cls == "octa"
            else ")"
        )
    )
    return FrameGeometry(position, spin, words)
