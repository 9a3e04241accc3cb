"""The live view in Foxglove: the station's telemetry on foxglove-sdk's WebSocket server.

Off unless asked (``quadgs --foxglove [PORT]``), bound to 127.0.0.1 like the page. It carries
the channels of an MCAP recording (:mod:`groundstation.mcap_writer`: ``/telemetry`` and
``/vehicle/pose``) and the vehicle's status lines on ``/log``, stamped with the station's wall
clock at reception. Foxglove connects to ``ws://127.0.0.1:PORT``; the server only publishes,
it accepts no commands.
"""

from __future__ import annotations

import json
import time

import foxglove

from quadgs.groundstation.mcap_writer import (
    FRAME_TRANSFORM_SCHEMA,
    LOG_SCHEMA,
    LOG_TOPIC,
    POSE_TOPIC,
    TELEMETRY_TOPIC,
    log_message,
    pose_message,
    telemetry_message,
    telemetry_schema,
)
from quadgs.groundstation.station import RING_COLUMNS, Station
from quadgs.protocol.errors import LinkError

#: Foxglove's usual WebSocket port.
DEFAULT_PORT = 8765
_COLUMNS = tuple(c for c in RING_COLUMNS if not c.startswith("true_"))


class FoxgloveLive:
    """The station's lines, published to Foxglove while it runs.

    Parameters
    ----------
    station : Station
        Its line and status listeners feed the channels.
    port : int
        TCP port on 127.0.0.1; 0 picks a free one (read :attr:`port` after :meth:`start`).
    """

    def __init__(self, station: Station, port: int = DEFAULT_PORT) -> None:
        self.station = station
        self.port = port
        self._context = foxglove.Context()
        self._server: foxglove.WebSocketServer | None = None
        self._channels: dict[str, foxglove.Channel] = {}
        self._wall_offset_s = time.time() - station.clock()

    def start(self) -> None:
        """Start the server and subscribe to the station."""
        try:
            self._server = foxglove.start_server(
                name="quadgs", host="127.0.0.1", port=self.port, context=self._context
            )
        except RuntimeError as error:
            raise LinkError(f"cannot serve Foxglove on 127.0.0.1:{self.port}: {error}") from None
        self.port = self._server.port
        for topic, schema in (
            (TELEMETRY_TOPIC, telemetry_schema(_COLUMNS)),
            (POSE_TOPIC, FRAME_TRANSFORM_SCHEMA),
            (LOG_TOPIC, LOG_SCHEMA),
        ):
            # named as Foxglove's own types are, so that its panels recognise them
            named = foxglove.Schema(
                name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode()
            )
            self._channels[topic] = foxglove.Channel(
                topic, schema=named, message_encoding="json", context=self._context
            )
        self.station.add_line_listener(self._on_line)
        self.station.add_status_listener(self._on_status)

    @property
    def url(self) -> str:
        """Where Foxglove connects."""
        return f"ws://127.0.0.1:{self.port}"

    def _now_ns(self, station_s: float) -> int:
        return round((station_s + self._wall_offset_s) * 1e9)

    def _on_line(self, kind: str, rx_s: float, values: dict[str, float]) -> None:
        if self._server is None:
            return
        t_ns = self._now_ns(rx_s)
        row = {**values, "rx_s": rx_s}
        self._channels[TELEMETRY_TOPIC].log(telemetry_message(_COLUMNS, row), log_time=t_ns)
        pose = pose_message(values, t_ns)
        if pose is not None:
            self._channels[POSE_TOPIC].log(pose, log_time=t_ns)

    def _on_status(self, text: str) -> None:
        if self._server is None:
            return
        t_ns = self._now_ns(self.station.clock())
        self._channels[LOG_TOPIC].log(log_message(text, t_ns), log_time=t_ns)

    def close(self) -> None:
        """Stop the server (listeners left on the station then do nothing)."""
        server, self._server = self._server, None
        if server is not None:
            server.stop()
