"""What the ground station sends, when, and on whose behalf (``docs/protocol.md``).

Pure state machines: no threads, no I/O, time passed in. :class:`CommandScheduler` turns the
pilot's sticks and buttons into uplink packets by the firmware's sending policy, decides ARM,
and keeps re-sending KILL until telemetry shows the motors stopped. :class:`ControlArbiter`
decides who is the pilot: a browser tab or a MAVLink ground station.

Sending policy (PROTOCOL.md):

- ``v2`` handles every complete packet each tick: a frame ``VAR 1, 2, 3, 5`` every 50 ms
  (20 Hz) while a pilot holds control, whether or not a stick moved. One-off packets (ARM,
  telemetry profile, divider) ride in the next frame after the height packet, so that ARM
  meets the stick-down height the vehicle has just been told.
- ``thesis`` reads one packet per 20 ms tick: ``VAR 1, 2, 3`` round-robin, one packet per
  25 ms on average and never two within one 20 ms tick, so its 128-byte receive buffer
  never fills.
- KILL goes out at once, three times, ahead of anything queued. ``v2``: ``VAR 4 = 0`` and then
  once per frame period until a full-profile line shows ``armed = 0`` and all four PWM at 0.
  ``thesis`` has no motors command: KILL can only force the stick-down height
  (``h_ref = 0``), held until the pilot releases the kill (:meth:`CommandScheduler.release_kill`),
  as the thesis firmware has no ARM either.
- When the pilot is lost (the controlling tab closed) roll and pitch return to centre, the
  height reference stays where it was (moving it would change the vehicle's state silently),
  and after :data:`CENTRE_HOLD_S` of centred frames ``v2``'s stream stops so that the
  vehicle's own failsafe lands it. The ``thesis`` firmware has no failsafe: its stream goes on
  with the centred attitude and the held height.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace

from quadgs.protocol.firmwares import FirmwareName, WireFirmware, capabilities
from quadgs.protocol.uplink import (
    D_MAX,
    DIVIDER_MAX,
    MOTORS_ARM,
    MOTORS_KILL,
    PROFILE_BASIC,
    PROFILE_FULL,
    Packet,
    Var,
    height_ref_to_value,
    pitch_ref_to_value,
    roll_ref_to_value,
)
from quadgs.simulator.params import NOMINAL

#: v2: one frame of VAR 1, 2, 3, 5 every this many seconds (20 Hz, PROTOCOL.md).
FRAME_PERIOD_S = 0.05
#: thesis: at most one packet every this many seconds (PROTOCOL.md).
THESIS_PACKET_PERIOD_S = 0.025
#: thesis: never two packets closer than one firmware tick (it reads one per tick).
THESIS_MIN_GAP_S = NOMINAL.firmware.period_s
#: KILL goes out this many times at once.
KILL_BURST = 3
#: ARM is repeated in this many further frames unless telemetry shows the vehicle armed
#: first (a lost packet would otherwise leave the pilot wondering).
ARM_REPEATS = 4
#: After the pilot is lost, v2 keeps streaming centred setpoints this long, then goes silent.
CENTRE_HOLD_S = 0.25
#: While nobody flies, a disarmed vehicle whose height reference differs from the station's
#: stick by more than this [m] is sent the stick's height (v2 boots with h_ref = 0.5 m, which
#: the page would show as the reference until a pilot's tab connects) ...
REF_SYNC_M = 0.01
#: ... at most this often [s].
REF_SYNC_PERIOD_S = 1.0
#: Largest roll or pitch setpoint the uplink can express [rad] (D = +-10 deg).
MAX_ANGLE_RAD = math.radians(D_MAX)
#: Height reference range [m]: the stick fully down is 0, fully up 1.
HEIGHT_REF_RANGE_M = (0.0, 1.0)
_HEARTBEAT_MODULO = 255  # VALUE must stay below the start byte


@dataclass(frozen=True)
class Sticks:
    """The pilot's setpoints as the vehicle will decode them.

    Attributes
    ----------
    roll_ref_rad : float
        Roll setpoint [rad], +-10 deg.
    pitch_ref_rad : float
        Pitch setpoint [rad], +-10 deg, nose up positive.
    height_ref_m : float
        Height reference [m], 0 (stick down) to 1.
    """

    roll_ref_rad: float = 0.0
    pitch_ref_rad: float = 0.0
    height_ref_m: float = 0.0

    def clamped(self) -> Sticks:
        """The same sticks limited to what the uplink can carry."""
        lo, hi = HEIGHT_REF_RANGE_M
        return Sticks(
            roll_ref_rad=min(max(self.roll_ref_rad, -MAX_ANGLE_RAD), MAX_ANGLE_RAD),
            pitch_ref_rad=min(max(self.pitch_ref_rad, -MAX_ANGLE_RAD), MAX_ANGLE_RAD),
            height_ref_m=min(max(self.height_ref_m, lo), hi),
        )

    def packets(self) -> tuple[Packet, Packet, Packet]:
        """VAR 1, 2, 3 packets for these sticks (PROTOCOL.md's decoding, inverted)."""
        return (
            Packet(int(Var.ROLL), roll_ref_to_value(self.roll_ref_rad)),
            Packet(int(Var.PITCH), pitch_ref_to_value(self.pitch_ref_rad)),
            Packet(int(Var.HEIGHT), height_ref_to_value(self.height_ref_m)),
        )


@dataclass(frozen=True)
class Decision:
    """The answer to a request: accepted or not, and why, in words for the pilot."""

    accepted: bool
    reason: str


def kill_capability(firmware: FirmwareName) -> str:
    """What KILL can do with ``firmware``, in one sentence for the page."""
    if not capabilities(firmware).has_kill:
        return (
            f"The {firmware} firmware has no motors command: KILL can only command the "
            "stick-down height (h_ref = 0). The controller then descends, but the motors keep "
            "running until the vehicle's power is cut."
        )
    return "KILL stops the motors at once (VAR 4 = 0) and is latched until ARM."


class CommandScheduler:
    """The uplink's sending policy for one vehicle, as a pure state machine.

    Call :meth:`poll` at or after :meth:`next_deadline_s`; send what it returns, in order.
    Send what :meth:`kill` returns at once.

    Parameters
    ----------
    firmware : str
        A name of :data:`quadgs.protocol.firmwares.TABLE`; its capabilities decide the policy.
    arm_max_height_ref_m : float
        ARM is refused above this height reference [m] (PROTOCOL.md, v2).
    """

    def __init__(
        self,
        firmware: WireFirmware,
        arm_max_height_ref_m: float = NOMINAL.firmware.arm_max_height_ref_m,
    ) -> None:
        self.firmware = firmware
        self.caps = capabilities(firmware)
        self.arm_max_height_ref_m = arm_max_height_ref_m
        self._sticks = Sticks()
        self._streaming = False
        self._stop_stream_at_s: float | None = None
        self._next_s: float | None = None
        self._round_robin = 0
        self._heartbeat = 0
        self._one_offs: deque[Packet] = deque()
        self._kill_latched = False
        self._kill_resend = False
        self._kill_confirmed = False
        self._arm_repeats = 0
        #: The newest full telemetry showed the vehicle disarmed with every motor at 0.
        self._vehicle_stopped = False
        self._next_ref_sync_s = -math.inf

    # -- state -----------------------------------------------------------------------------

    @property
    def sticks(self) -> Sticks:
        """The setpoints going out now (a kill forces the stick-down height)."""
        return self._sticks

    @property
    def streaming(self) -> bool:
        """Whether setpoints go out periodically (a pilot holds control)."""
        return self._streaming

    @property
    def kill_latched(self) -> bool:
        """KILL was pressed and not yet released by ARM (v2) or :meth:`release_kill`."""
        return self._kill_latched

    @property
    def kill_pending(self) -> bool:
        """KILL is still being re-sent (v2: telemetry has not shown the motors stopped)."""
        return self._kill_resend

    @property
    def kill_confirmed(self) -> bool:
        """Telemetry has shown ``armed = 0`` and all PWM at 0 since the last KILL."""
        return self._kill_confirmed

    # -- pilot input -----------------------------------------------------------------------

    def set_sticks(
        self,
        roll_ref_rad: float | None = None,
        pitch_ref_rad: float | None = None,
        height_ref_m: float | None = None,
    ) -> Sticks:
        """Move some sticks; ``None`` leaves one as it is. Returns the sticks now in force.

        While a thesis kill is latched the height stays at 0 m.
        """
        sticks = replace(
            self._sticks,
            **{
                name: value
                for name, value in (
                    ("roll_ref_rad", roll_ref_rad),
                    ("pitch_ref_rad", pitch_ref_rad),
                    ("height_ref_m", height_ref_m),
                )
                if value is not None
            },
        ).clamped()
        if self._kill_latched and not self.caps.has_kill:
            sticks = replace(sticks, height_ref_m=0.0)
        self._sticks = sticks
        return sticks

    def start_stream(self, now_s: float) -> None:
        """A pilot holds control: send setpoints periodically from ``now_s`` [s]."""
        self._streaming = True
        self._stop_stream_at_s = None
        if self._next_s is None or self._next_s > now_s:
            self._next_s = now_s

    def stop_stream(self) -> None:
        """Stop sending setpoints at once (another station flies the vehicle now)."""
        self._streaming = False
        self._stop_stream_at_s = None

    def pilot_lost(self, now_s: float) -> None:
        """The pilot went away: centre roll and pitch; v2 falls silent after the hold.

        Parameters
        ----------
        now_s : float
            The current time [s].
        """
        self.set_sticks(roll_ref_rad=0.0, pitch_ref_rad=0.0)
        if self._streaming and self.caps.has_heartbeat:
            self._stop_stream_at_s = now_s + CENTRE_HOLD_S

    def request_arm(self, link_up: bool = True) -> Decision:
        """ARM if the rules allow; the packet rides in the next frame.

        Parameters
        ----------
        link_up : bool
            Whether the link to the vehicle is up.
        """
        if not self.caps.has_arm:
            return Decision(
                False,
                f"the {self.firmware} firmware has no ARM command: its motors run from power-on",
            )
        if not link_up:
            return Decision(False, "the link to the vehicle is down")
        if self._sticks.height_ref_m > self.arm_max_height_ref_m:
            return Decision(
                False,
                f"lower the height stick to the bottom first: it is at "
                f"{self._sticks.height_ref_m:.2f} m and ARM needs "
                f"<= {self.arm_max_height_ref_m:.2f} m",
            )
        self._kill_latched = False
        self._kill_resend = False
        self._kill_confirmed = False
        if self.caps.has_kill and self.caps.has_heartbeat and self._vehicle_stopped:
            # A v2 vehicle its failsafe landed refuses ARM until KILL (PROTOCOL.md), and the
            # station cannot see that latch. On a vehicle already stopped KILL changes nothing
            # else; on one still flying it would stop the motors, so only then is it left out.
            self._one_offs.append(Packet(int(Var.MOTORS), MOTORS_KILL))
            self._vehicle_stopped = False  # until telemetry shows it again
        self._one_offs.append(Packet(int(Var.MOTORS), MOTORS_ARM))
        self._arm_repeats = ARM_REPEATS
        return Decision(True, "ARM sent")

    def kill(self, now_s: float) -> list[Packet]:
        """KILL: latch, force the stick down, and return the burst to send at once.

        Parameters
        ----------
        now_s : float
            The current time [s].

        Returns
        -------
        list of Packet
            :data:`KILL_BURST` packets to send now, ahead of anything queued.
        """
        self._kill_latched = True
        self._kill_confirmed = False
        self._arm_repeats = 0
        self._one_offs = deque(p for p in self._one_offs if p.var != int(Var.MOTORS))
        self._sticks = replace(self._sticks, height_ref_m=0.0)
        if not self.caps.has_kill:
            packet = Packet(int(Var.HEIGHT), height_ref_to_value(0.0))
            # The firmware reads one packet per tick: leave it time to drain the burst.
            if self._next_s is not None:
                self._next_s = max(self._next_s, now_s + KILL_BURST * THESIS_PACKET_PERIOD_S)
        else:
            packet = Packet(int(Var.MOTORS), MOTORS_KILL)
            self._kill_resend = True
            if self._next_s is None:
                self._next_s = now_s + FRAME_PERIOD_S
        return [packet] * KILL_BURST

    def release_kill(self) -> None:
        """Thesis firmware: let the height stick move again after a kill."""
        self._kill_latched = False

    def request_telemetry(self, profile: int, divider: int, min_divider: int = 1) -> Decision:
        """Ask a v2 vehicle for a telemetry profile and divider (sent in the next frame).

        Parameters
        ----------
        profile : int
            ``PROFILE_BASIC`` or ``PROFILE_FULL``.
        divider : int
            Send every ``divider``-th tick, 1..50.
        min_divider : int
            The smallest divider the link's baud rate allows for this profile.
        """
        if not self.caps.telemetry_settable:
            return Decision(False, f"the {self.firmware} firmware has no telemetry profiles")
        if profile not in (PROFILE_BASIC, PROFILE_FULL):
            return Decision(False, f"unknown telemetry profile {profile}")
        if not 1 <= divider <= DIVIDER_MAX:
            return Decision(False, f"divider {divider} is outside 1..{DIVIDER_MAX}")
        if divider < min_divider:
            return Decision(
                False,
                f"divider {divider} would exceed 80 % of the baud rate: use {min_divider} or more",
            )
        self._one_offs.append(Packet(int(Var.PROFILE), profile))
        self._one_offs.append(Packet(int(Var.DIVIDER), divider))
        return Decision(True, f"telemetry profile {profile}, divider {divider} requested")

    # -- telemetry -------------------------------------------------------------------------

    def observe_telemetry(
        self,
        armed: bool | None,
        pwm_us: Sequence[float] | None,
        height_ref_m: float | None = None,
        now_s: float | None = None,
    ) -> None:
        """Feed what a telemetry line shows; a stopped vehicle ends the kill re-send.

        While no pilot streams, a disarmed vehicle (with ARM) whose height reference is not the
        station's stick is sent the stick's height (:data:`REF_SYNC_M`), so that what the page
        shows as the reference is the stick from the first line on.

        Parameters
        ----------
        armed : bool or None
            The line's ``armed`` field; ``None`` for a basic line, which cannot tell.
        pwm_us : sequence of float or None
            The four PWM values [us]; ``None`` for a basic line.
        height_ref_m : float or None
            The line's height reference ``z_ref`` [m], if it has one.
        now_s : float or None
            The current time [s] (needed with ``height_ref_m``).
        """
        if armed is None or pwm_us is None:
            return
        if (
            height_ref_m is not None
            and now_s is not None
            and not armed
            and not self._streaming
            and self.caps.has_arm
            and math.isfinite(height_ref_m)
            and abs(height_ref_m - self._sticks.height_ref_m) > REF_SYNC_M
            and now_s >= self._next_ref_sync_s
        ):
            self._next_ref_sync_s = now_s + REF_SYNC_PERIOD_S
            height = height_ref_to_value(self._sticks.height_ref_m)
            self._one_offs.append(Packet(int(Var.HEIGHT), height))
        if armed:
            self._arm_repeats = 0
        stopped = not armed and all(p == 0 for p in pwm_us)
        self._vehicle_stopped = stopped
        if self._kill_latched and stopped:
            self._kill_confirmed = True
            self._kill_resend = False

    # -- timing ----------------------------------------------------------------------------

    def next_deadline_s(self) -> float | None:
        """When :meth:`poll` next has something to send [s]; ``None`` for nothing planned."""
        if self._one_offs and not self._streaming:
            return -math.inf
        if self._streaming or self._kill_resend:
            return self._next_s
        return None

    def poll(self, now_s: float) -> list[Packet]:
        """The packets due at ``now_s`` [s], in sending order."""
        if self._stop_stream_at_s is not None and now_s >= self._stop_stream_at_s:
            self._streaming = False
            self._stop_stream_at_s = None
        if not self._streaming:
            out: list[Packet] = []
            if self._one_offs and self.caps.packets_per_tick is None:
                out.extend(self._one_offs)
                self._one_offs.clear()
            if self._kill_resend and self._next_s is not None and now_s >= self._next_s:
                out.insert(0, Packet(int(Var.MOTORS), MOTORS_KILL))
                self._advance(now_s, FRAME_PERIOD_S)
            return out
        if self._next_s is None:
            self._next_s = now_s
        if now_s < self._next_s:
            return []
        if self.caps.packets_per_tick == 1:
            self._one_offs.clear()  # nothing but VAR 1, 2, 3 exists there
            packet = self._sticks.packets()[self._round_robin]
            self._round_robin = (self._round_robin + 1) % 3
            # A 25 ms cadence on average; a late wake-up catches up by at most one packet per
            # firmware tick, which the firmware drains, so its buffer never fills.
            assert self._next_s is not None
            self._next_s = max(
                round(self._next_s + THESIS_PACKET_PERIOD_S, 9), now_s + THESIS_MIN_GAP_S
            )
            return [packet]
        out = []
        if self._kill_resend:
            out.append(Packet(int(Var.MOTORS), MOTORS_KILL))
        out.extend(self._sticks.packets())
        arm = Packet(int(Var.MOTORS), MOTORS_ARM)
        if self._arm_repeats > 0 and arm not in self._one_offs:
            out.append(arm)
            self._arm_repeats -= 1
        out.extend(self._one_offs)
        self._one_offs.clear()
        out.append(Packet(int(Var.HEARTBEAT), self._heartbeat))
        self._heartbeat = (self._heartbeat + 1) % _HEARTBEAT_MODULO
        self._advance(now_s, FRAME_PERIOD_S)
        return out

    def _advance(self, now_s: float, period_s: float) -> None:
        assert self._next_s is not None
        # Rounded to the nanosecond so that the cadence does not creep by float error.
        self._next_s = round(self._next_s + period_s, 9)
        # After a stall, resume the cadence from now instead of sending a burst to catch up.
        if self._next_s <= now_s:
            self._next_s = now_s + period_s


class ControlArbiter:
    """Who is the pilot: one browser tab or one MAVLink ground station; the others watch.

    A controller is named by an id: a tab by viser's client id (an ``int``), a ground station
    by :func:`gcs_id` (``"mavlink:255"``). Whoever first joins (a tab opening) or first
    commands (:meth:`claim`: a tab's stick, a ground station's ARM or MANUAL_CONTROL) while
    nobody holds control becomes the pilot; anyone else takes over only by asking
    (:meth:`take_over`). When the pilot leaves (a tab closed, a ground station's heartbeats
    stopped) nobody holds control until someone joins, claims or asks. KILL is nobody's to
    grant: every controller may send it, and the arbiter is not asked.

    Pure bookkeeping; the lock only makes check-and-set one step, because tabs (viser's
    threads) and ground stations (the MAVLink thread) ask at the same time.
    """

    def __init__(self) -> None:
        self._holder: int | str | None = None
        self._lock = threading.Lock()

    @property
    def holder(self) -> int | str | None:
        """The pilot's id, or ``None``."""
        return self._holder

    def join(self, client_id: int | str) -> bool:
        """A tab opened; returns whether it became the pilot."""
        return self.claim(client_id)

    def claim(self, client_id: int | str) -> bool:
        """``client_id`` commands: it becomes the pilot if nobody is; returns whether it is."""
        with self._lock:
            if self._holder is None:
                self._holder = client_id
            return self._holder == client_id

    def take_over(self, client_id: int | str) -> int | str | None:
        """``client_id`` becomes the pilot; returns the previous pilot (or ``None``)."""
        with self._lock:
            previous, self._holder = self._holder, client_id
        return previous if previous != client_id else None

    def leave(self, client_id: int | str) -> bool:
        """``client_id`` went away; returns whether it was the pilot (the pilot is now lost)."""
        with self._lock:
            if self._holder == client_id:
                self._holder = None
                return True
            return False

    def may_fly(self, client_id: int | str) -> bool:
        """Whether input from ``client_id`` may move the sticks or arm."""
        return self._holder == client_id


#: The prefix of a MAVLink ground station's controller id.
GCS_PREFIX = "mavlink:"


def gcs_id(system_id: int) -> str:
    """The controller id of the MAVLink ground station with MAVLink system id ``system_id``."""
    return f"{GCS_PREFIX}{system_id}"


def describe_controller(holder: int | str | None) -> str:
    """Who holds control, in words for the page: ``"tab 3"``, ``"MAVLink ground station 255"``."""
    if holder is None:
        return "nobody"
    if isinstance(holder, str) and holder.startswith(GCS_PREFIX):
        return f"MAVLink ground station {holder[len(GCS_PREFIX) :]}"
    return f"tab {holder}"
