"""The pilot script's messages (pure) and its websocket's authentication (a real socket)."""

from __future__ import annotations

import json
import math
import queue

import pytest

from quadgs.groundstation.control import MAX_ANGLE_RAD, Sticks
from quadgs.groundstation.gamepad import (
    MAX_STEP_S,
    Arm,
    FrameReport,
    Kill,
    Lost,
    PilotMessageError,
    StickInput,
    next_sticks,
    parse,
)
from quadgs.groundstation.pilot_socket import PATH, PilotSocket
from quadgs.groundstation.scene_rate import MIN_SCENE_HZ, TARGET_FPS, next_scene_hz


def sticks(**values) -> dict:
    return {"sticks": {"roll_deg": 0.0, "pitch_deg": 0.0, "climb_mps": 0.0, **values}}


def test_a_centred_climb_stick_holds_the_height_and_a_full_one_climbs_at_its_rate():
    now = Sticks(height_ref_m=0.4)
    held = next_sticks(now, parse(sticks()), 0.05)
    assert held.height_ref_m == pytest.approx(0.4)
    up = next_sticks(now, parse(sticks(climb_mps=0.5)), 0.05)
    assert up.height_ref_m == pytest.approx(0.4 + 0.025)
    # A late message after a gap moves the height by at most MAX_STEP_S of climb.
    late = next_sticks(now, parse(sticks(climb_mps=-0.5)), 3.0)
    assert late.height_ref_m == pytest.approx(0.4 - 0.5 * MAX_STEP_S)


def test_an_absolute_axis_sets_the_height_and_angles_are_limited():
    request = parse(sticks(height_m=0.7, roll_deg=45.0, pitch_deg=-3.0))
    assert isinstance(request, StickInput)
    out = next_sticks(Sticks(height_ref_m=0.1), request, 0.05)
    assert out.height_ref_m == pytest.approx(0.7)
    assert out.roll_ref_rad == pytest.approx(MAX_ANGLE_RAD)
    assert out.pitch_ref_rad == pytest.approx(math.radians(-3.0))


def test_buttons_and_loss_parse_and_bad_messages_are_refused():
    assert parse({"kill": True}) == Kill()
    assert parse({"arm": True, "down": True}) == Arm(down=True)
    assert parse({"arm": True}) == Arm(down=False)  # no proof of the stick down: not down
    assert parse({"lost": "gamepad x disconnected"}) == Lost("gamepad x disconnected")
    for bad in ([], {"sticks": {"roll_deg": float("nan")}}, {"sticks": {"climb_mps": "1"}}, {}):
        with pytest.raises(PilotMessageError):
            parse(bad)


def test_a_page_that_falls_behind_gets_a_slower_3d_view_and_one_that_keeps_up_a_faster():
    report = parse({"frames": {"sent": 50, "drawn": 24, "span_s": 2.0}})
    assert report == FrameReport(sent_fps=25.0, drawn_fps=12.0)
    with pytest.raises(PilotMessageError):
        parse({"frames": {"sent": 5, "drawn": 5, "span_s": 0}})
    push_hz = 25.0
    # Behind and below target: the 3D view slows, down to its floor, never below.
    hz = push_hz
    for _ in range(20):
        slower = next_scene_hz(hz, report.sent_fps, report.drawn_fps, push_hz)
        assert slower < hz or slower == MIN_SCENE_HZ
        hz = slower
    assert hz == MIN_SCENE_HZ
    # Behind but at the target (a 50 Hz tick on a 30 fps page): left as it is.
    assert next_scene_hz(10.0, 50.0, TARGET_FPS + 5, push_hz) == 10.0
    # Drawing all it is sent: faster again, up to the push rate (a GPU page never slows).
    for _ in range(20):
        hz = next_scene_hz(hz, 25.0, 25.0, push_hz)
    assert hz == push_hz


def test_the_socket_admits_only_a_tab_token_from_the_page_origin():
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    got: queue.Queue = queue.Queue()
    server = PilotSocket("127.0.0.1", 8123, lambda tab, request, step: got.put((tab, request)))
    try:
        token = server.register(7)
        url = f"ws://127.0.0.1:{server.port}{PATH}?token="
        for origin, tok in (
            ("http://127.0.0.1:8123", "guessed"),
            ("http://evil.example:80", token),
            ("https://127.0.0.1:9999", token),
        ):
            with pytest.raises(InvalidStatus):
                connect(url + tok, origin=origin, open_timeout=5).close()
        with connect(url + token, origin="http://127.0.0.1:8123", open_timeout=5) as ws:
            ws.send(json.dumps({"kill": True}))
            assert got.get(timeout=5) == (7, Kill())
            ws.send(json.dumps(sticks(roll_deg=2.0)))
            tab, request = got.get(timeout=5)
            assert tab == 7 and isinstance(request, StickInput)
        # Closing a connection that was flying counts as the pad lost.
        assert got.get(timeout=5) == (7, Lost("the page's pilot connection closed"))
        server.forget(7)
        with pytest.raises(InvalidStatus):
            connect(url + token, origin="http://127.0.0.1:8123", open_timeout=5).close()
    finally:
        server.close()
