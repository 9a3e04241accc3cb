"""The vehicle on a MAVLink 2 endpoint: pymavlink's connection beside a :class:`Station`.

Two threads. The receiver waits on the connection, decodes what arrives
(:func:`quadgs.mavlink.incoming.decode`) and carries out what the rules allow: ARM and the
sticks only for the controller the shared :class:`ControlArbiter` names, KILL (forced disarm)
from anyone. The sender sends HEARTBEAT and SYS_STATUS at 1 Hz, each telemetry line's messages
as it arrives, the vehicle's status lines, and steps the pilot input at 20 Hz; it also notices
a ground station whose heartbeats stopped, which is handled like a closed tab.

Whatever arrives, the link keeps working: a message that fails is logged once per reason
(the station's log and :mod:`logging`) and counted in :attr:`MavlinkEndpoint.ignored`.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Mapping
from pathlib import Path

from quadgs.groundstation.control import (
    ControlArbiter,
    describe_controller,
    gcs_id,
    kill_capability,
)
from quadgs.groundstation.station import Station
from quadgs.mavlink import incoming, outgoing
from quadgs.mavlink.signing import (
    DEFAULT_ENDPOINT,
    MavlinkEndpointError,
    check_endpoint,
    signing_key,
)
from quadgs.protocol.firmwares import Firmware, capabilities

log = logging.getLogger(__name__)

#: The environment variable that may hold the signing key (a passphrase or 64 hex digits).
KEY_ENV = "QUADGS_MAVLINK_KEY"
#: HEARTBEAT and SYS_STATUS period [s].
HEARTBEAT_PERIOD_S = 1.0
#: The pilot input is stepped this often [s] (the uplink's 20 Hz frame).
PILOT_PERIOD_S = 0.05
#: An ARM already sent this recently [s] is acknowledged again without sending another.
ARM_PENDING_S = 1.0
#: A normal (not forced) disarm is allowed at or below this height [m]: landed.
LANDED_HEIGHT_M = 0.05
#: The receiver handles at most this many messages per wake-up before the sender may run.
_BATCH = 64
_SELECT_S = 0.1
_WARNING = outgoing.mav.MAV_SEVERITY_WARNING
_INFO = outgoing.mav.MAV_SEVERITY_INFO
_UNSUPPORTED = outgoing.mav.MAV_RESULT_UNSUPPORTED


def read_key(path: str | None, environ: Mapping[str, str] = os.environ) -> bytes | None:
    """The signing key from ``path`` (a file holding it), else from :data:`KEY_ENV`, else None."""
    if path is not None:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as error:
            raise MavlinkEndpointError(
                f"cannot read the MAVLink key file {path}: {error.strerror}"
            ) from None
        return signing_key(text)
    text = environ.get(KEY_ENV)
    return None if text is None else signing_key(text)


def _mavutil():
    # pymavlink picks MAVLink 1 or 2 by this variable when a connection is made; every
    # ground station of today speaks 2, and signing needs it.
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    return mavutil


class MavlinkEndpoint:
    """The station's vehicle as MAVLink system 1 on ``endpoint``.

    Parameters
    ----------
    station : Station
        Started by the caller (its link may come up later).
    arbiter : ControlArbiter
        Who holds control, shared with the dashboard's tabs.
    endpoint : str
        pymavlink's name for it: ``udpout:HOST:PORT`` (default ``udpout:127.0.0.1:14550``),
        ``udpin:HOST:PORT``, ``tcp:HOST:PORT``, ``tcpin:HOST:PORT`` or ``/dev/ttyUSB0,57600``.
    key : bytes or None
        The 32-byte signing key; required beyond loopback. With a key every message out is
        signed and every message in must be.
    clock : callable
        Monotonic time [s].
    """

    def __init__(
        self,
        station: Station,
        arbiter: ControlArbiter,
        endpoint: str = DEFAULT_ENDPOINT,
        key: bytes | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        check_endpoint(endpoint, key)
        self.station = station
        self.arbiter = arbiter
        self.endpoint = endpoint
        self.key = key
        self.clock = clock
        #: Messages not acted on, by reason.
        self.ignored: Counter[str] = Counter()
        #: Messages received (BAD_DATA included).
        self.received = 0
        self._conn = None
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._threads: list[threading.Thread] = []
        self._heartbeats = incoming.Heartbeats()
        self._pilot = incoming.PilotInput()
        self._state_lock = threading.Lock()
        self._line: tuple[str, float, dict[str, float]] | None = None
        self._texts: deque[tuple[str, int]] = deque(maxlen=32)
        self._text_id = 0
        self._arm_sent_s = -float("inf")
        self._in_control: int | None = None  # the system id we last saw holding control

    # -- life cycle ------------------------------------------------------------------------

    def start(self) -> None:
        """Open the connection and start both threads."""
        mavutil = _mavutil()
        try:
            self._conn = mavutil.mavlink_connection(
                self.endpoint,
                source_system=outgoing.SYSTEM_ID,
                source_component=outgoing.COMPONENT_ID,
                dialect="common",
                autoreconnect=True,
            )
        except (OSError, ValueError) as error:
            raise MavlinkEndpointError(
                f"cannot open MAVLink endpoint {self.endpoint}: {error}"
            ) from None
        if self.key is not None:
            # No unsigned message is accepted: the callback that could allow some is not set.
            self._conn.setup_signing(self.key, sign_outgoing=True)
        self.station.add_line_listener(self._on_line)
        self.station.add_status_listener(self._on_status_line)
        for target, name in ((self._receiver, "rx"), (self._sender, "tx")):
            thread = threading.Thread(target=target, name=f"quadgs-mavlink-{name}", daemon=True)
            thread.start()
            self._threads.append(thread)
        self.station.log(f"MAVLink: the vehicle is system {outgoing.SYSTEM_ID} on {self.endpoint}")

    def close(self) -> None:
        """Stop both threads and close the connection."""
        self._stop.set()
        self._wake.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        if self._conn is not None:
            self._conn.close()

    def __enter__(self) -> MavlinkEndpoint:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- station side (the link's thread) ---------------------------------------------------

    def _on_line(self, kind: str, rx_s: float, values: dict[str, float]) -> None:
        with self._state_lock:
            self._line = (kind, rx_s, dict(values))
        self._wake.set()

    def _on_status_line(self, text: str) -> None:
        self._say(text, outgoing.mav.MAV_SEVERITY_INFO)

    def _say(self, text: str, severity: int) -> None:
        with self._state_lock:
            self._texts.append((text, severity))
        self._wake.set()

    # -- sending ---------------------------------------------------------------------------

    def _send(self, messages) -> None:
        conn = self._conn
        if conn is None:
            return
        with self._send_lock:
            for message in messages:
                try:
                    conn.mav.send(message)
                except OSError as error:  # a serial radio unplugged: the next send retries
                    self._log_once("sending failed", str(error))

    def _sender(self) -> None:
        next_beat = self.clock()
        next_pilot = next_beat
        while not self._stop.is_set():
            try:
                now = self.clock()
                if now >= next_beat:
                    next_beat = now + HEARTBEAT_PERIOD_S
                    self._send(self._beat_messages())
                if now >= next_pilot:
                    next_pilot = now + PILOT_PERIOD_S
                    self._step_control(now)
                with self._state_lock:
                    line, self._line = self._line, None
                    texts = list(self._texts)
                    self._texts.clear()
                if line is not None:
                    kind, rx_s, values = line
                    self._send(outgoing.telemetry(kind, values, rx_s))
                for text, severity in texts:
                    self._send(self._statustext(text, severity))
            except Exception as error:  # the vehicle's messages must outlive any one failure
                self._log_once("sending failed", repr(error))
            wait_s = min(next_beat, next_pilot) - self.clock()
            if wait_s > 0:
                self._wake.wait(wait_s)
                self._wake.clear()

    def _statustext(self, text: str, severity: int) -> list:
        with self._state_lock:
            # a chunked text needs an id of its own (1..65535) so that chunks are joined right
            self._text_id = self._text_id % 65535 + 1
            text_id = self._text_id
        return outgoing.statustext(text, severity, text_id)

    def _beat_messages(self) -> list:
        status = self.station.status()
        telemetry = status.last_line_age_s is not None and status.last_line_age_s < 2.0
        return [
            outgoing.heartbeat(status.armed, status.failsafe, status.kill_latched, telemetry),
            outgoing.sys_status(status.lines, sum(status.rejected.values())),
        ]

    def _step_control(self, now: float) -> None:
        for system_id in self._heartbeats.lost(now):
            if self.arbiter.leave(gcs_id(system_id)):
                self._pilot.reset()
                self.station.pilot_present(False)
                lands = self._firmware.has_heartbeat
                failsafe = "; the vehicle's failsafe lands it" if lands else ""
                self.station.log(
                    f"MAVLink ground station {system_id} stopped sending heartbeats while in "
                    f"control: handled like a closed tab (roll and pitch centred, height held"
                    f"{failsafe})"
                )
        holder = self.arbiter.holder
        ours = self._in_control
        if ours is not None and holder != gcs_id(ours):
            self._in_control = None
            self._pilot.reset()
            if holder is not None:
                self._say(f"control taken by {describe_controller(holder)}", _WARNING)
        if self._in_control is None:
            return
        setpoints = self._pilot.step(now, self.station.sticks.height_ref_m)
        if setpoints is not None:
            self.station.set_sticks(
                setpoints.roll_ref_rad, setpoints.pitch_ref_rad, setpoints.height_ref_m
            )

    @property
    def _firmware(self) -> Firmware:
        return capabilities(self.station.config.firmware)

    # -- receiving -------------------------------------------------------------------------

    def _receiver(self) -> None:
        conn = self._conn
        assert conn is not None
        while not self._stop.is_set():
            try:
                conn.select(_SELECT_S)
                batch = []
                with self._send_lock:
                    while len(batch) < _BATCH:
                        msg = conn.recv_msg()
                        if msg is None:
                            break
                        batch.append(msg)
                for msg in batch:
                    self.received += 1
                    self._handle(msg)
            except Exception as error:  # one bad message or read must not end the link
                self._log_once("receiving failed", repr(error))
                self._stop.wait(_SELECT_S)

    def _log_once(self, reason: str, detail: str = "") -> None:
        self.ignored[reason] += 1
        if self.ignored[reason] == 1:
            text = f"MAVLink: {reason}" + (f" ({detail})" if detail else "") + " (logged once)"
            self.station.log(text)
            log.warning(text)

    def _ack(self, request, command: int, accepted: bool, reason: str = "", result=-1) -> None:
        messages = [
            outgoing.command_ack(command, accepted, request.system_id, request.component_id, result)
        ]
        if reason:
            messages += self._statustext(reason, _WARNING if not accepted else _INFO)
        self._send(messages)

    def _handle(self, msg) -> None:
        request = incoming.decode(msg)
        now = self.clock()
        if isinstance(request, incoming.Ignored):
            self._log_once(request.reason, request.detail)
            if request.command is not None:
                self._ack(request, request.command, False, request.reason)
        elif isinstance(request, incoming.Beat):
            self._heartbeats.beat(request.system_id, now)
        elif isinstance(request, incoming.Disarm):
            self._disarm(request)
        elif isinstance(request, incoming.Arm):
            self._arm(request, now)
        elif isinstance(request, incoming.Sticks):
            if self._claim(request, now):
                self._pilot.set(request, now)
            else:
                self._log_once(
                    f"pilot input from MAVLink ground station {request.system_id} ignored: "
                    f"{describe_controller(self.arbiter.holder)} holds control"
                )
        elif isinstance(request, incoming.Control):
            self._control(request, now)
        elif isinstance(request, incoming.Unsupported):
            self._log_once(f"MAV_CMD {request.command} is not supported")
            self._ack(request, request.command, False, result=_UNSUPPORTED)

    def _claim(self, request: incoming.Request, now: float) -> bool:
        """The first to command takes control; returns whether ``request``'s sender has it."""
        gid = gcs_id(request.system_id)
        was = self.arbiter.holder == gid
        if not self.arbiter.claim(gid):
            return False
        if not was:
            self._took_control(request.system_id, now, "took control")
        return True

    def _took_control(self, system_id: int, now: float, verb: str, take: bool = False) -> None:
        self._in_control = system_id
        self._pilot.reset()
        self._heartbeats.beat(system_id, now)  # it has a timeout's grace to send heartbeats
        if take:
            # An explicit take-over: from another quadgs station too (docs/fleet.md).
            self.station.take_control()
        else:
            self.station.pilot_present(True)
        self.station.log(f"MAVLink ground station {system_id} {verb}")

    def _arm(self, request: incoming.Arm, now: float) -> None:
        command = outgoing.mav.MAV_CMD_COMPONENT_ARM_DISARM
        if not self._claim(request, now):
            reason = (
                f"{describe_controller(self.arbiter.holder)} holds control: take over first "
                "(CHANGE_OPERATOR_CONTROL)"
            )
            self._ack(request, command, False, f"ARM refused: {reason}")
            return
        status = self.station.status()
        if status.armed:
            self._ack(request, command, True)
            return
        if now - self._arm_sent_s < ARM_PENDING_S:
            self._ack(request, command, True)  # a retry of an ARM on its way
            return
        decision = self.station.arm()
        if decision.accepted:
            self._arm_sent_s = now
            self._ack(request, command, True)
        else:
            self._ack(request, command, False, f"ARM refused: {decision.reason}")

    def _disarm(self, request: incoming.Disarm) -> None:
        command = outgoing.mav.MAV_CMD_COMPONENT_ARM_DISARM
        if request.forced:
            self.station.kill()
            self.station.log(
                f"KILL (forced disarm) from MAVLink ground station {request.system_id}"
            )
            # the thesis firmware cannot stop its motors: say what KILL did instead
            reply = "" if self._firmware.has_kill else kill_capability(self._firmware.name)
            self._ack(request, command, True, reply)
            return
        status = self.station.status()
        height = self.station.window(1.0).get("z")
        landed = height is not None and len(height) > 0 and height[-1] <= LANDED_HEIGHT_M
        if status.armed and not (landed or status.landing_cut):
            self._ack(
                request,
                command,
                False,
                "DISARM refused: flying; land first or force the disarm (param2 21196 = KILL)",
            )
            return
        if status.armed:
            self.station.kill()
            self.station.log(f"DISARM from MAVLink ground station {request.system_id}")
        self._ack(request, command, True)

    def _control(self, request: incoming.Control, now: float) -> None:
        gid = gcs_id(request.system_id)
        if request.take:
            self.arbiter.take_over(gid)
            if self._in_control != request.system_id:
                self._took_control(request.system_id, now, "took over control", take=True)
        elif self.arbiter.leave(gid):
            self._in_control = None
            self._pilot.reset()
            self.station.pilot_present(False)
            self.station.log(f"MAVLink ground station {request.system_id} released control")
        ack = outgoing.mav.MAVLink_change_operator_control_ack_message(
            request.system_id, 0 if request.take else 1, 0
        )
        self._send([ack])
