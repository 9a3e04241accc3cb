"""The ground station without its page: a link, the telemetry parser, state and recorder.

:class:`Station` owns one :class:`protocol.links.Link`. Its sender thread runs the
:class:`~groundstation.control.CommandScheduler`; the link's receiver thread parses
telemetry into a bounded ring (:class:`Ring`) and the flight recorder. Every public method
is safe to call from any thread (the page calls them from viser's thread pool).

Vehicle state the telemetry cannot state directly is inferred and named as such:

- ``failsafe``: armed, and the station has sent nothing valid for the firmware's failsafe
  timeout, or the vehicle's ``z_ref`` has fallen below the height reference sent.
- ``landing_cut``: armed while all four PWM are 0 (the landing cut stops the motors but
  leaves ``StopEngine`` set).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from quadgs.errors import QuadgsError
from quadgs.groundstation.control import CommandScheduler, Decision, Sticks
from quadgs.groundstation.recorder import FlightRecorder
from quadgs.protocol.budget import divider_for_baud
from quadgs.protocol.control_gate import ClaimReply
from quadgs.protocol.downlink import (
    FULL_FIELDS,
    BasicTelemetry,
    FieldsHeader,
    FullTelemetry,
    Rejected,
    StatusLine,
    TelemetryDecoder,
)
from quadgs.protocol.firmwares import WireFirmware, capabilities
from quadgs.protocol.uplink import PROFILE_BASIC, PROFILE_FULL
from quadgs.simulator.params import NOMINAL

log = logging.getLogger(__name__)

#: Ground truth kept beside each telemetry row for a simulated vehicle (sample and hold).
TRUTH_COLUMNS: tuple[str, ...] = (
    "true_phi",
    "true_theta",
    "true_psi",
    "true_h",
    "true_w",
    "true_x",
    "true_y",
)
#: Columns of the ring: the station's receive time, the full profile, the truth.
RING_COLUMNS: tuple[str, ...] = ("rx_s", *FULL_FIELDS, *TRUTH_COLUMNS)
#: Truth JSON keys (PROTOCOL.md) -> ring column.
_TRUTH_KEYS = {
    "phi": "true_phi",
    "theta": "true_theta",
    "psi": "true_psi",
    "h": "true_h",
    "w": "true_w",
    "x": "true_x",
    "y": "true_y",
}
_PWM = ("pwm1", "pwm2", "pwm3", "pwm4")
_FAILSAFE_SAG_M = 0.02
#: A telemetry request is repeated after this long [s] if the other profile still arrives.
PROFILE_RETRY_S = 1.0
#: An unanswered claim is asked again this often [s], this many times in all, before the
#: vehicle is taken for one that does not arbitrate. Its token can reach a station before its
#: control queryable does (two routers joining as the station starts): CI met a first claim
#: that went unanswered and a station that never asked again.
CLAIM_RETRY_S = 1.0
CLAIM_TRIES = 6


class Ring:
    """A fixed-size table of float rows, oldest overwritten first; thread-safe.

    Parameters
    ----------
    columns : tuple of str
        Column names.
    capacity : int
        Rows kept.
    """

    def __init__(self, columns: tuple[str, ...], capacity: int) -> None:
        self.columns = columns
        self.index = {name: i for i, name in enumerate(columns)}
        self._data = np.full((capacity, len(columns)), np.nan)
        self._count = 0
        self._lock = threading.Lock()

    @property
    def capacity(self) -> int:
        """Rows kept at most."""
        return self._data.shape[0]

    def __len__(self) -> int:
        with self._lock:
            return min(self._count, self.capacity)

    @property
    def total(self) -> int:
        """Rows ever appended."""
        return self._count

    def append(self, row: np.ndarray) -> None:
        """Append one row (length ``len(columns)``)."""
        with self._lock:
            self._data[self._count % self.capacity] = row
            self._count += 1

    def last(self, n: int | None = None) -> np.ndarray:
        """A copy of the newest ``n`` rows (all kept rows for ``None``), oldest first."""
        with self._lock:
            kept = min(self._count, self.capacity)
            n = kept if n is None else min(n, kept)
            end = self._count % self.capacity
            idx = (np.arange(end - n, end)) % self.capacity
            return self._data[idx].copy()

    def since(self, t0: float, time_column: str = "rx_s") -> np.ndarray:
        """A copy of the rows whose ``time_column`` is at least ``t0``, oldest first.

        ``time_column`` must not decrease from row to row (the receive time does not). Only
        the rows returned are copied: a short window of a long ring stays cheap.
        """
        column = self.index[time_column]
        with self._lock:
            kept = min(self._count, self.capacity)
            end = self._count % self.capacity
            idx = np.arange(end - kept, end) % self.capacity
            first = int(np.searchsorted(self._data[idx, column], t0, side="left"))
            return self._data[idx[first:]].copy()


@dataclass(frozen=True)
class StationConfig:
    """What the station knows about the vehicle and the link.

    Attributes
    ----------
    firmware : str
        ``"v2"`` or ``"thesis"``.
    source : str
        ``"serial"``, ``"zenoh"`` or ``"sim"`` (recording metadata).
    vehicle_id : str
        The vehicle's id (recording metadata; zenoh key).
    baud : int or None
        The serial link's baud rate [bit/s]; ``None`` when no serial line limits the link.
    history_s : float
        Telemetry kept for the plots [s]; memory is bounded by it.
    full_profile_on_connect : bool
        Ask a v2 vehicle for the full profile when the link comes up (the page shows it).
    """

    firmware: WireFirmware = "v2"
    source: str = "sim"
    vehicle_id: str = "sim"
    baud: int | None = None
    history_s: float = 120.0
    full_profile_on_connect: bool = True


@dataclass(frozen=True)
class StationStatus:
    """The vehicle and link at a glance (a snapshot)."""

    firmware: WireFirmware
    link_state: str
    armed: bool | None
    failsafe: bool
    landing_cut: bool
    kill_latched: bool
    kill_pending: bool
    kill_confirmed: bool
    streaming: bool
    sticks: Sticks
    profile: str | None
    last_line_age_s: float | None
    rx_Bps: float
    tx_Bps: float
    baud: int | None
    baud_use: float | None
    lines: int
    unsent_bytes: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    recording: str | None = None
    #: Time [s] since the link went down (``None`` while it is up or before it first was).
    link_down_s: float | None = None
    #: The vehicle flown, and this station's name in the fleet (None on a serial link).
    vehicle_id: str = "sim"
    station: str | None = None
    #: Whether this station may fly the vehicle (see :meth:`Station.in_control`), and the
    #: station the vehicle names as its holder (None: nobody, or nothing arbitrates).
    in_control: bool = True
    control_holder: str | None = None


class SwitchError(QuadgsError, ValueError):
    """The station cannot fly the vehicle asked for."""


class Station:
    """A link to one vehicle, its telemetry and the pilot's commands.

    Parameters
    ----------
    link : protocol.links.Link
        Not yet opened; :meth:`start` opens it and :meth:`close` closes it.
    config : StationConfig
        Firmware, source, vehicle id, baud rate.
    recorder : FlightRecorder or None
        Where recordings go; ``None`` for no recording.
    clock : callable
        Monotonic time [s].
    """

    def __init__(
        self,
        link,
        config: StationConfig,
        recorder: FlightRecorder | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.link = link
        self.config = config
        self.recorder = recorder
        self.clock = clock
        period_s = NOMINAL.firmware.period_s
        self.ring = Ring(RING_COLUMNS, int(config.history_s / period_s) + 1)
        self.messages: deque[tuple[float, str]] = deque(maxlen=200)
        self._lock = threading.RLock()
        self._send_lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._scheduler = CommandScheduler(config.firmware)
        self._decoder = TelemetryDecoder()
        self._truth = np.full(len(TRUTH_COLUMNS), np.nan)
        self._armed: bool | None = None
        self._last_full: dict[str, float] = {}
        self._profile: str | None = None
        self._last_line_s: float | None = None
        self._last_sent_s: float | None = None
        self._line_listeners: list[Callable[[str, float, dict[str, float]], None]] = []
        self._status_listeners: list[Callable[[str], None]] = []
        self._thread: threading.Thread | None = None
        self._wanted_profile: tuple[bool, int] | None = None
        self._profile_requested_s = -math.inf
        self._seen_up = False
        self._link_name: str | None = None
        self._link_down_at_s: float | None = None
        #: A pilot (tab or ground station) is present, and a claim is on its way.
        self._pilot = False
        self._claiming = False
        self._held = False

    # -- life cycle ------------------------------------------------------------------------

    def start(self) -> None:
        """Open the link and start sending."""
        self.link.set_receiver(self._on_bytes)
        self.link.set_state_listener(self._on_link_state)
        self.link.set_control_listener(self._on_holder)
        self.link.open()
        self._thread = threading.Thread(target=self._sender, name="quadgs-sender", daemon=True)
        self._thread.start()
        if self._link_up() and not self._seen_up:
            self._on_link_state(self.link.state)

    def close(self) -> None:
        """Stop sending, close the link and the recording (joins the sender thread)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.link.close()
        if self.recorder is not None:
            self.recorder.close()

    def __enter__(self) -> Station:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- commands --------------------------------------------------------------------------

    def set_sticks(
        self,
        roll_ref_rad: float | None = None,
        pitch_ref_rad: float | None = None,
        height_ref_m: float | None = None,
    ) -> Sticks:
        """Move sticks (``None`` keeps one); returns the sticks in force (see control.py)."""
        with self._lock:
            return self._scheduler.set_sticks(roll_ref_rad, pitch_ref_rad, height_ref_m)

    @property
    def sticks(self) -> Sticks:
        """The setpoints going out."""
        with self._lock:
            return self._scheduler.sticks

    def pilot_present(self, present: bool) -> None:
        """A pilot took control (stream on) or was lost (centre, then v2 goes silent).

        On a shared link (zenoh) a present pilot first claims the vehicle, without taking it
        from another station, and streams once the vehicle grants it (or does not answer: it
        does not arbitrate); a lost one releases it, so its failsafe or another station takes
        over.
        """
        shared = self.link.station is not None  # other stations may fly this vehicle
        with self._lock:
            self._pilot = present
            now = self.clock()
            if not present:
                self._scheduler.pilot_lost(now)
            elif not shared:
                self._scheduler.start_stream(now)
        self._wake.set()
        if present and shared:
            self._claim_in_background()  # streams once the vehicle grants it
        elif shared:
            threading.Thread(target=self.link.release_claim, daemon=True).start()

    # -- one controller per vehicle, across stations ----------------------------------------

    def in_control(self) -> bool:
        """Whether this station may fly its vehicle.

        True where nothing arbitrates (a serial link, a vehicle that does not answer claims),
        where the vehicle names this station, or while a claim is on its way to a vehicle
        nobody holds.
        """
        link = self.link
        if not link.arbitrated:
            return True
        holder = link.control_holder
        return holder == link.station or (self._claiming and holder is None)

    def control_free(self) -> bool:
        """Whether no station holds the vehicle (so that a claim of this station is granted)."""
        return self.link.control_holder is None

    def take_control(self) -> ClaimReply | None:
        """Take the vehicle from whichever station holds it (explicit), and stream.

        Taken from another station, the sticks start level at the height reference the
        vehicle's telemetry shows, so the vehicle holds where it is.

        Returns the vehicle's answer (None where nothing arbitrates). Blocks for the reply:
        call it from the page's handler threads, never from a link callback.
        """
        with self._lock:
            self._pilot = True
            if self._held_by_other():
                # Bumpless: hold the height the vehicle flies now, level, rather than send
                # this station's stale sticks (often the floor) to a vehicle in the air.
                z_ref = self._last_full.get("z_ref")
                if z_ref is not None and math.isfinite(z_ref):
                    self._scheduler.set_sticks(0.0, 0.0, z_ref)
        reply = self.link.claim(take=True)
        if reply is None or reply.granted:
            with self._lock:
                self._scheduler.start_stream(self.clock())
            self._wake.set()
        if reply is not None:
            self.log(f"{self.config.vehicle_id}: {reply.reason}")
        return reply

    def _held_by_other(self) -> bool:
        holder = self.link.control_holder
        return holder is not None and holder != self.link.station

    def _claim_in_background(self) -> None:
        if self.link.station is None:
            return  # a serial link: nobody else can fly this vehicle
        with self._lock:
            self._claiming = True
        threading.Thread(target=self._claim, name="quadgs-claim", daemon=True).start()

    def _claim(self) -> None:
        try:
            reply = self.link.claim(take=False)
            tries = 1
            while reply is None and tries < CLAIM_TRIES and self._still_claiming():
                # Meanwhile fly it as a vehicle that does not arbitrate; a later answer
                # still stops the stream if another station turns out to hold it.
                self._stream_if_pilot()
                self._stop.wait(CLAIM_RETRY_S)
                if not self._still_claiming():
                    break
                reply = self.link.claim(take=False)
                tries += 1
        finally:
            with self._lock:
                self._claiming = False
        if reply is None or reply.granted:
            # Granted, or a vehicle that does not arbitrate (or not up: its UP claims again).
            self._stream_if_pilot()
            return
        with self._lock:
            self._scheduler.stop_stream()
        self.log(
            f"{self.config.vehicle_id} is flown by station {reply.holder}: "
            "this station watches (Take control to fly it)"
        )

    def _still_claiming(self) -> bool:
        """Whether an unanswered claim is worth asking again: a pilot, an open station, a
        vehicle in reach that has not yet spoken about who holds it."""
        return (
            self._pilot and not self._stop.is_set() and self._link_up() and not self.link.arbitrated
        )

    def _stream_if_pilot(self) -> None:
        with self._lock:
            if self._pilot:
                self._scheduler.start_stream(self.clock())
        self._wake.set()

    def _on_holder(self, holder: str | None) -> None:
        """The vehicle named its holder (zenoh's thread): another station's means we lost it."""
        me = self.link.station
        with self._lock:
            held, self._held = self._held, holder == me
            lost = held and holder is not None and holder != me
            if lost:
                self._scheduler.stop_stream()
            # The vehicle let go of this station while its pilot flies and the link is up:
            # its token lapsed on a loaded machine, or a claim raced a reconnection. Nobody
            # else holds it, so claim it again rather than stream to a vehicle nobody holds
            # (CI met that: the vehicle named no holder for good, the pilot at the sticks).
            lapsed = held and holder is None and self._pilot and self._link_up()
        if lost:
            self.log(
                f"station {holder} took control of {self.config.vehicle_id}: "
                "this station stopped sending setpoints and watches"
            )
        if lapsed:
            self.log(f"{self.config.vehicle_id} let go of this station: claiming it again")
            self._claim_in_background()

    def arm(self) -> Decision:
        """ARM if the rules allow (control.py); the reason is for the pilot."""
        with self._lock:
            decision = self._scheduler.request_arm(link_up=self._link_up())
        self._wake.set()
        return decision

    def kill(self) -> float:
        """KILL: three packets at once, on the caller's thread, then re-sent until stopped.

        Returns
        -------
        float
            The station's clock [s] when the burst was handed to the link.
        """
        with self._lock:
            burst = self._scheduler.kill(self.clock())
        sent_s = self._send(b"".join(p.to_bytes() for p in burst))
        self._wake.set()
        return sent_s

    def switch_vehicle(self, vehicle_id: str, firmware: WireFirmware) -> None:
        """Fly vehicle ``vehicle_id`` (running ``firmware``) instead, on the same link.

        The previous vehicle is released (its failsafe or another station takes over), the
        plots and the recorder start afresh on the new one, and a present pilot claims it.

        Raises
        ------
        SwitchError
            If the link carries one vehicle only (serial).
        """
        retarget = getattr(self.link, "retarget", None)
        if retarget is None:
            raise SwitchError(f"a {self.config.source} link carries one vehicle only")
        with self._lock:
            self._scheduler.stop_stream()
            self._held = False
        retarget(vehicle_id)  # releases the old vehicle's claim
        with self._lock:
            self.config = replace(self.config, vehicle_id=vehicle_id, firmware=firmware)
            self._scheduler = CommandScheduler(firmware)
            self._decoder = TelemetryDecoder()
            self.ring = Ring(RING_COLUMNS, self.ring.capacity)
            self._truth = np.full(len(TRUTH_COLUMNS), np.nan)
            self._armed = None
            self._last_full = {}
            self._profile = None
            self._last_line_s = None
            self._wanted_profile = None
            self._profile_requested_s = -math.inf
            self._seen_up = False
            self._link_name = None
            self._link_down_at_s = None
            pilot = self._pilot
        if self.recorder is not None:
            self.recorder.follow(vehicle=vehicle_id, firmware=firmware)
        self.log(f"now flying vehicle {vehicle_id} ({firmware})")
        if self._link_up():
            # Its token came before the reset above: take the link's UP as new.
            self._on_link_state(self.link.state)
        if pilot:
            self.pilot_present(True)

    def release_kill(self) -> None:
        """Thesis firmware: free the height stick after a kill."""
        with self._lock:
            self._scheduler.release_kill()

    def request_telemetry(self, full: bool, divider: int) -> Decision:
        """Ask a v2 vehicle for a telemetry profile and divider that fit the baud rate.

        The request is repeated while the telemetry still shows the other profile (a packet
        lost on the way, a vehicle that rebooted), at most every :data:`PROFILE_RETRY_S`.
        """
        profile = PROFILE_FULL if full else PROFILE_BASIC
        with self._lock:
            decision = self._scheduler.request_telemetry(profile, divider, self.min_divider(full))
            if decision.accepted:
                self._wanted_profile = (full, divider)
                self._profile_requested_s = self.clock()
        self._wake.set()
        return decision

    def _check_profile(self, now: float, full: bool) -> None:
        wanted = self._wanted_profile
        if wanted is None or wanted[0] == full or now - self._profile_requested_s < PROFILE_RETRY_S:
            return
        self.log(f"the vehicle still sends the {'full' if full else 'basic'} profile: asking again")
        self.request_telemetry(*wanted)

    def min_divider(self, full: bool) -> int:
        """The smallest telemetry divider under 80 % of the baud rate (1 with no baud)."""
        if self.config.baud is None:
            return 1
        return divider_for_baud(self.config.baud, "full" if full else "basic")

    def feed_truth(self, truth: dict[str, float]) -> None:
        """Ground truth of a simulated vehicle (PROTOCOL.md's truth JSON)."""
        values = np.full(len(TRUTH_COLUMNS), np.nan)
        for key, column in _TRUTH_KEYS.items():
            if key in truth:
                values[TRUTH_COLUMNS.index(column)] = float(truth[key])
        with self._lock:
            self._truth = values

    def latest_truth(self) -> dict[str, float]:
        """The newest ground truth by ring column (NaN before any, or for a real vehicle)."""
        with self._lock:
            return dict(zip(TRUTH_COLUMNS, (float(v) for v in self._truth), strict=True))

    def add_line_listener(self, callback: Callable[[str, float, dict[str, float]], None]) -> None:
        """Call ``callback(kind, rx_s, values)`` on the link's thread for every data line."""
        self._line_listeners.append(callback)

    def add_status_listener(self, callback: Callable[[str], None]) -> None:
        """Call ``callback(text)`` on the link's thread for every status line of the vehicle."""
        self._status_listeners.append(callback)

    # -- reads -----------------------------------------------------------------------------

    def window(self, seconds: float) -> dict[str, np.ndarray]:
        """The last ``seconds`` of telemetry, column by column (copies)."""
        now = self.clock()
        rows = self.ring.since(now - seconds)
        return {name: rows[:, i] for i, name in enumerate(RING_COLUMNS)}

    def status(self) -> StationStatus:
        """A snapshot of the vehicle and the link."""
        now = self.clock()
        with self._lock:
            scheduler = self._scheduler
            armed = self._armed
            full = self._last_full
            link = self.link.stats()
            pwm_zero = bool(full) and all(full.get(p, 1.0) == 0.0 for p in _PWM)
            silent_s = math.inf if self._last_sent_s is None else now - self._last_sent_s
            sag = (
                bool(full)
                and full.get("z_ref", 0.0) < scheduler.sticks.height_ref_m - _FAILSAFE_SAG_M
            )
            failsafe = (
                bool(armed)
                and capabilities(self.config.firmware).has_heartbeat
                and (silent_s > NOMINAL.firmware.failsafe_timeout_s or sag)
            )
            baud = self.config.baud
            return StationStatus(
                firmware=self.config.firmware,
                link_state=self._link_state_name(),
                armed=armed,
                failsafe=failsafe,
                landing_cut=bool(armed) and pwm_zero,
                kill_latched=scheduler.kill_latched,
                kill_pending=scheduler.kill_pending,
                kill_confirmed=scheduler.kill_confirmed,
                streaming=scheduler.streaming,
                sticks=scheduler.sticks,
                profile=self._profile,
                last_line_age_s=None if self._last_line_s is None else now - self._last_line_s,
                rx_Bps=link.rx_bytes_per_s,
                tx_Bps=link.tx_bytes_per_s,
                baud=baud,
                baud_use=link.rx_use,
                unsent_bytes=link.unsent_bytes,
                lines=self.ring.total,
                rejected=dict(self._decoder.rejected),
                recording=None if self.recorder is None else self.recorder.active_name,
                link_down_s=None if self._link_down_at_s is None else now - self._link_down_at_s,
                vehicle_id=self.config.vehicle_id,
                station=self.link.station,
                in_control=self.in_control(),
                control_holder=self.link.control_holder,
            )

    # -- internals -------------------------------------------------------------------------

    def _link_up(self) -> bool:
        return self._link_state_name() == "UP"

    def _link_state_name(self) -> str:
        state = self.link.state
        return getattr(state, "name", str(state))

    def _send(self, data: bytes) -> float:
        with self._send_lock:
            self.link.send(data)
            now = self.clock()
        with self._lock:
            self._last_sent_s = now
        return now

    def _on_link_state(self, state) -> None:
        name = getattr(state, "name", str(state))
        with self._lock:
            if name == self._link_name:
                return  # said once per change, however often the link repeats it
            self._link_name = name
            was = {True: "ARMED", False: "disarmed", None: "nothing yet"}[self._armed]
            if name == "UP":
                self._link_down_at_s = None
            elif self._seen_up and self._link_down_at_s is None:
                self._link_down_at_s = self.clock()
        self.log(f"link {name.lower()}")
        if name == "UP":
            log.info("link up: %s", self.config.vehicle_id)
        elif self._seen_up:
            log.warning("link %s: %s, last seen %s", name.lower(), self.config.vehicle_id, was)
        if name == "UP":
            self._seen_up = True
            if self._pilot and not self._held:
                # The vehicle came (back): a pilot waiting for it claims it now.
                self._claim_in_background()
        if (
            name == "UP"
            and capabilities(self.config.firmware).telemetry_settable
            and self.config.full_profile_on_connect
            and self._wanted_profile is None
        ):
            divider = self.min_divider(True)
            decision = self.request_telemetry(True, divider)
            self.log(f"asked the vehicle for the full telemetry profile, divider {divider}")
            if not decision.accepted:
                self.log(decision.reason)

    def log(self, text: str) -> None:
        """Add a line to the status log the page shows."""
        self.messages.append((self.clock(), text))

    def _sender(self) -> None:
        while not self._stop.is_set():
            try:
                with self._lock:
                    now = self.clock()
                    packets = self._scheduler.poll(now)
                    deadline = self._scheduler.next_deadline_s()
                if packets:
                    self._send(b"".join(p.to_bytes() for p in packets))
                if self.recorder is not None:
                    self.recorder.flush_if_due()
            except Exception:  # the setpoint stream must outlive any one failure
                log.exception("station: sending failed; going on")
                deadline = None
            wait_s = 0.1 if deadline is None else min(0.1, max(0.0, deadline - self.clock()))
            if wait_s > 0:
                self._wake.wait(wait_s)
                self._wake.clear()

    def _on_bytes(self, data: bytes) -> None:
        now = self.clock()
        with self._lock:
            parsed = self._decoder.feed(data)
        for item in parsed:
            if isinstance(item, FullTelemetry):
                self._on_full(now, item.values)
            elif isinstance(item, BasicTelemetry):
                self._on_basic(now, item)
            elif isinstance(item, StatusLine):
                self.log(f"vehicle: {item.text}")
                for listener in self._status_listeners:
                    listener(item.text)
            elif isinstance(item, FieldsHeader):
                self._profile = "full"
            elif isinstance(item, Rejected):
                continue

    def _row(self, now: float, values: dict[str, float]) -> np.ndarray:
        row = np.full(len(RING_COLUMNS), np.nan)
        row[0] = now
        for name, value in values.items():
            i = self.ring.index.get(name)
            if i is not None:
                row[i] = value
        row[1 + len(FULL_FIELDS) :] = self._truth
        return row

    def _on_full(self, now: float, values: dict[str, float]) -> None:
        self._check_profile(now, full=True)
        with self._lock:
            self._profile = "full"
            self._last_line_s = now
            armed = bool(values.get("armed", 0.0))
            was_armed = self._armed
            self._armed = armed
            self._last_full = values
            self._scheduler.observe_telemetry(
                armed, [values.get(p, 0.0) for p in _PWM], values.get("z_ref"), now
            )
            row = self._row(now, values)
        self.ring.append(row)
        if was_armed is not None and was_armed != armed:
            self.log("vehicle armed" if armed else "vehicle disarmed")
        if self.recorder is not None:
            self.recorder.write(dict(zip(RING_COLUMNS, row, strict=True)), armed=armed, now_s=now)
        for listener in self._line_listeners:
            listener("full", now, values)

    def _on_basic(self, now: float, item: BasicTelemetry) -> None:
        self._check_profile(now, full=False)
        values = {"z": item.height_m, "w": item.w_mps}
        with self._lock:
            self._profile = "basic"
            self._last_line_s = now
            row = self._row(now, values)
        self.ring.append(row)
        if self.recorder is not None:
            self.recorder.write(dict(zip(RING_COLUMNS, row, strict=True)), armed=None, now_s=now)
        for listener in self._line_listeners:
            listener("basic", now, values)
