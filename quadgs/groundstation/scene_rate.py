"""Pure: how often one tab's 3D view is redrawn, so that its instruments keep their frame rate.

Every pose sent to the 3D view makes the page render its WebGL canvas once; in software
rendering (no GPU) one such render costs tens of milliseconds whatever the scene holds, and
the horizon and tapes, drawn on the same page's frames, fall below their target
(``benchmarks/bench_gs_instruments.py``). The instruments are what the pilot flies by, so
they get every push; the 3D view gets what the page can afford after them.

The page's pilot script reports, about once a second, how many instrument frames it was sent
and how many it drew (:class:`~quadgs.groundstation.gamepad.FrameReport`).
:func:`next_scene_hz` lowers the 3D view's rate while the instruments draw fewer than
:data:`TARGET_FPS` frames per second (and fewer than they were sent), and raises it again
while they draw everything they get. On a page with a GPU nothing is ever lowered.
"""

from __future__ import annotations

#: The instruments' frame rate the 3D view makes room for [frames/s] (issue 13).
TARGET_FPS = 20.0
#: Slowest 3D view [Hz]: the vehicle still visibly moves.
MIN_SCENE_HZ = 2.0
#: Each report below target multiplies the 3D rate by this ...
DOWN = 0.6
#: ... and each report that drew all it was sent by this.
UP = 1.25
#: "All it was sent": at least this share of the frames sent was drawn.
KEPT_UP = 0.9


def next_scene_hz(scene_hz: float, sent_fps: float, drawn_fps: float, push_hz: float) -> float:
    """The 3D view's next rate [Hz] after one report of the page.

    Parameters
    ----------
    scene_hz : float
        The 3D view's rate now [Hz].
    sent_fps : float
        Instrument frames sent to the page per second over the report's span.
    drawn_fps : float
        Instrument frames the page drew per second over the same span.
    push_hz : float
        The pusher's rate [Hz]: the 3D view never goes faster.

    Returns
    -------
    float
        Between :data:`MIN_SCENE_HZ` and ``push_hz``.
    """
    behind = drawn_fps < KEPT_UP * sent_fps
    if behind and drawn_fps < TARGET_FPS:
        scene_hz *= DOWN
    elif not behind:
        scene_hz *= UP
    return min(max(scene_hz, MIN_SCENE_HZ), push_hz)
