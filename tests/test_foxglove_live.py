"""The live Foxglove view: a real WebSocket client speaking Foxglove's protocol to the server.

The station reads a fake serial vehicle (a pty); what the client receives must be what the
vehicle sent, on the channels an MCAP recording has, under Foxglove's schema names.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time

import pytest
import websockets

pytest.importorskip("foxglove", reason="the live view needs foxglove-sdk (quadgs[foxglove])")

from quadgs.groundstation.foxglove_live import FoxgloveLive
from quadgs.groundstation.station import Station, StationConfig
from quadgs.protocol.downlink import FULL_FIELDS, format_fields_header, format_full
from quadgs.protocol.links import open_link

SUBPROTOCOL = "foxglove.sdk.v1"


async def receive(url: str, send_lines, want: set[str], timeout_s: float = 10.0):
    """Subscribe to every channel, call ``send_lines()``, collect one message per topic."""
    got: dict[str, tuple[int, dict]] = {}
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as ws:
        advertised: dict[int, dict] = {}
        while not want <= {c["topic"] for c in advertised.values()}:
            message = json.loads(await asyncio.wait_for(ws.recv(), timeout_s))
            if message.get("op") == "advertise":
                advertised.update({c["id"]: c for c in message["channels"]})
        subscriptions = [{"id": cid, "channelId": cid} for cid in advertised]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        deadline = time.monotonic() + timeout_s
        while not want <= set(got) and time.monotonic() < deadline:
            send_lines()
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.2)
            except TimeoutError:
                continue
            if isinstance(frame, bytes) and frame[0] == 1:  # message data
                _, sub_id, t_ns = struct.unpack("<BIQ", frame[:13])
                got.setdefault(advertised[sub_id]["topic"], (t_ns, json.loads(frame[13:])))
    return advertised, got


def test_live_view_publishes_telemetry_pose_and_status(pty_device):
    link = open_link(f"serial://{pty_device.path}?baud=115200")
    station = Station(link, StationConfig(firmware="v2", source="serial", vehicle_id="pty"))
    station.start()
    live = FoxgloveLive(station, port=0)
    live.start()
    values = dict.fromkeys(FULL_FIELDS, 0.0) | {"t_ms": 4000, "armed": 1, "phi": 0.25, "z": 0.5}
    try:
        assert live.url.startswith("ws://127.0.0.1:")

        def send_lines() -> None:
            pty_device.write(format_fields_header())
            pty_device.write(format_full([values[f] for f in FULL_FIELDS]))
            pty_device.write(b"Calculating offset. Please wait\r\n")

        before_ns = time.time_ns()
        want = {"/telemetry", "/vehicle/pose", "/log"}
        advertised, got = asyncio.run(receive(live.url, send_lines, want))
    finally:
        live.close()
        station.close()
    names = {c["topic"]: c["schemaName"] for c in advertised.values()}
    assert names["/vehicle/pose"] == "foxglove.FrameTransform"
    assert names["/log"] == "foxglove.Log"
    assert set(got) == want
    t_ns, row = got["/telemetry"]
    assert row["phi"] == pytest.approx(0.25) and row["t_ms"] == 4000 and row["armed"] == 1
    assert before_ns - 1e9 < t_ns < time.time_ns()  # stamped with the wall clock at reception
    assert got["/vehicle/pose"][1]["translation"]["z"] == pytest.approx(0.5)
    assert got["/log"][1]["message"] == "Calculating offset. Please wait"


def test_a_busy_port_is_one_line(pty_device):
    link = open_link(f"serial://{pty_device.path}?baud=115200")
    station = Station(link, StationConfig(firmware="v2", source="serial", vehicle_id="pty"))
    first = FoxgloveLive(station, port=0)
    first.start()
    try:
        from quadgs.protocol.errors import LinkError

        with pytest.raises(LinkError, match=f"cannot serve Foxglove on 127.0.0.1:{first.port}"):
            FoxgloveLive(station, port=first.port).start()
    finally:
        first.close()
