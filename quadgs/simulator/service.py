"""The live simulated vehicle on zenoh (PROTOCOL.md's keys), in real time.

:class:`VehicleService` steps a :class:`~simulator.vehicle.SimulatedVehicle` (or H7's
``simulator.avr.AvrVehicle`` for ``firmware="avr"``) every 20 ms of wall time divided by
``speed``, on monotonic deadlines (tick ``k`` is due at ``start + k T / speed``, so one late
tick does not delay the next), and

- publishes the firmware's downlink bytes on ``quad/<id>/downlink``;
- publishes one JSON truth record per tick on ``quad/<id>/truth``;
- feeds every sample of ``quad/<id>/uplink`` to the vehicle (any chunking), the controlling
  station's whole and anyone else's KILL only (:class:`ControlAuthority`: the
  ``control``/``controller`` keys of docs/fleet.md);
- holds the liveliness token ``quad/<id>/alive`` while it runs;
- answers ``quad/<id>/info`` with the vehicle id, firmware, model and parameters.

The session listens only on the endpoint given (127.0.0.1 by default), authenticates every
session that connects and gives stations only their keys (a ``vehicle`` role session,
:mod:`quadgs.protocol.links.zenoh_trust`), with multicast scouting off, and a 1 s lease so
that a frozen vehicle's token disappears within a second.
A service that falls more than a second behind (a stopped process, a starved machine)
re-bases its clock instead of running a burst of catch-up ticks.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import math
import threading
import time
from collections.abc import Iterable, Sequence

import numpy as np
import zenoh

from quadgs.errors import QuadgsError
from quadgs.protocol.errors import LinkError, ProtocolError
from quadgs.protocol.firmwares import Firmware, FirmwareName, capabilities
from quadgs.protocol.links.zenoh_control import ControlAuthority
from quadgs.protocol.links.zenoh_keys import (
    alive_key,
    downlink_key,
    info_key,
    truth_key,
    uplink_key,
    zenoh_config,
)
from quadgs.simulator.effects import Effect, effect_tuple
from quadgs.simulator.params import NOMINAL, VehicleParams
from quadgs.simulator.vehicle import SimulatedVehicle

#: Lateness samples kept for :meth:`VehicleService.lateness_s` (a minute at 50 Hz).
LATENESS_WINDOW = 3000
#: Behind by more than this [s]: re-base the clock rather than catch up.
MAX_BACKLOG_S = 1.0
#: The session's lease [ms]: peers see the token vanish this soon after a freeze. Not 1 s
#: as stations and routers: a vehicle service shares its process with a 50 Hz simulation,
#: and with 1 s its token was declared gone while it still flew, for good, in about one run
#: of four of tests/test_fleet_control.py on this 2-core machine (none in 8 runs at 3 s).
LEASE_MS = 3000


class ServiceError(QuadgsError, ValueError):
    """A vehicle service that cannot be set up as asked."""


def firmware_of(name: str) -> Firmware:
    """The capabilities of the firmware a simulated vehicle is to run (``ServiceError`` if none)."""
    try:
        return capabilities(name)
    except ProtocolError as error:
        raise ServiceError(str(error)) from None


def make_vehicle(
    firmware: FirmwareName,
    effects: Iterable[Effect] = (),
    seed: int = 0,
    params: VehicleParams = NOMINAL,
):
    """The vehicle for ``firmware``: the Python twin, or the AVR sketch in simavr for ``avr``.

    Raises
    ------
    ServiceError
        For an unknown firmware, or ``avr`` when ``simulator.avr`` cannot be imported.
    """
    if firmware_of(firmware).simulator == "simavr":
        try:
            from quadgs.simulator.avr import AvrVehicle
        except ImportError as error:
            raise ServiceError(
                f"--firmware avr needs the simavr harness (simulator.avr): {error}"
            ) from None
        return AvrVehicle(effects=effects, seed=seed, params=params)
    return SimulatedVehicle(firmware, effects, seed, params)


def _warm_up(params: VehicleParams) -> None:
    # The kernels load from numba's cache (or compile) on their first call: do that on a
    # throwaway vehicle so the first real tick is on time.
    spare = SimulatedVehicle("v2", params=params)
    while spare.ticks < 2:
        spare.step()


class VehicleService:
    """A simulated vehicle served on zenoh in real time (or ``speed`` times it).

    Parameters
    ----------
    vehicle_id : str
        The ``<id>`` of the keys.
    listen : str
        Zenoh endpoint to listen on.
    firmware : str
        ``"v2"``, ``"thesis"`` or ``"avr"``.
    effects : iterable of Effect
        Effects to inject.
    seed : int
        Noise seed.
    speed : float
        Simulated seconds per wall-clock second (> 0).
    params : VehicleParams
        The vehicle.
    config_file : str, optional
        A zenoh configuration file (routers, other hosts); ``listen`` adds to it.
    connect : str or sequence of str, optional
        Routers to connect to (a fleet); ``listen`` may then be None.
    """

    def __init__(
        self,
        vehicle_id: str = "sim",
        listen: str | None = "tcp/127.0.0.1:7447",
        firmware: FirmwareName = "v2",
        effects: Iterable[Effect] = (),
        seed: int = 0,
        speed: float = 1.0,
        params: VehicleParams = NOMINAL,
        config_file: str | None = None,
        connect: str | Sequence[str] | None = None,
    ) -> None:
        if not 0 < speed < math.inf:
            raise ServiceError(f"speed must be a positive number, got {speed}")
        firmware_of(firmware)
        self.vehicle_id = vehicle_id
        self.keys = {
            "uplink": uplink_key(vehicle_id),
            "downlink": downlink_key(vehicle_id),
            "truth": truth_key(vehicle_id),
            "info": info_key(vehicle_id),
            "alive": alive_key(vehicle_id),
        }
        self.listen = listen
        self.firmware = firmware
        self.effects = effect_tuple(effects)
        self.seed = int(seed)
        self.speed = float(speed)
        self.params = params
        self.config_file = config_file
        self.connect = connect
        self.vehicle = None
        self.control: ControlAuthority | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._session: zenoh.Session | None = None
        self._declared: list = []
        self._lateness: collections.deque[float] = collections.deque(maxlen=LATENESS_WINDOW)
        #: Ticks stepped, uplink bytes received, clock re-bases.
        self.ticks = 0
        self.uplink_bytes = 0
        self.rebases = 0

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> VehicleService:
        """Open the session, declare the keys and start the real-time loop."""
        if self._thread is not None:
            return self
        self.vehicle = make_vehicle(self.firmware, self.effects, self.seed, self.params)
        if isinstance(self.vehicle, SimulatedVehicle):
            _warm_up(self.params)
        # A vehicle that only connects is its router's client: a router relays between its
        # clients but leaves two peers to meet directly, which a vehicle listening nowhere
        # cannot, so a station on the same router would never see it.
        only_connects = self.listen is None and self.connect is not None
        config = zenoh_config(
            listen=self.listen,
            connect=self.connect,
            mode="client" if only_connects else "peer",
            config_file=self.config_file,
            role="vehicle",
        )
        config.insert_json5("transport/link/tx/lease", str(LEASE_MS))
        try:
            self._session = zenoh.open(config)
        except Exception as error:  # zenoh raises its own ZError, e.g. address in use
            self.vehicle.close()
            reason = str(error).splitlines()[0] if str(error) else type(error).__name__
            if "in use" in reason.lower():
                reason = "address already in use"
            raise LinkError(f"cannot listen on {self.listen}: {reason}") from None
        s = self._session
        self._down = s.declare_publisher(
            self.keys["downlink"], congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._truth = s.declare_publisher(self.keys["truth"])
        #: Who controls the vehicle (one station at a time, KILL from anyone).
        self.control = ControlAuthority(s, self.vehicle_id, firmware_of(self.firmware).has_kill)
        self._declared = [
            self._down,
            self._truth,
            s.declare_subscriber(self.keys["uplink"], self._on_uplink),
            s.declare_queryable(self.keys["info"], self._on_info),
            s.liveliness().declare_token(self.keys["alive"]),
        ]
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"vehicle-{self.vehicle_id}")
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the loop, undeclare everything and close the session (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        for entity in reversed(self._declared):
            entity.undeclare()
        self._declared = []
        if self.control is not None:
            self.control.close()
            self.control = None
        if self._session is not None:
            self._session.close()
            self._session = None
        if self.vehicle is not None:
            self.vehicle.close()

    def __enter__(self) -> VehicleService:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- zenoh callbacks ----------------------------------------------------------------------
    def _on_uplink(self, sample: zenoh.Sample) -> None:
        data = self.control.filter(sample)
        with self._lock:
            self.uplink_bytes += len(data)
            if data:
                self.vehicle.receive(data)

    def info(self) -> dict[str, object]:
        """The info record: vehicle id, the vehicle's own description, parameters, speed.

        The vehicle describes itself (``info()`` of ``SimulatedVehicle`` or ``AvrVehicle``):
        firmware (``thesis`` or ``v2``), runtime, model name, effects, seed.
        """
        record: dict[str, object] = {"vehicle": self.vehicle_id, **self.vehicle.info()}
        record.setdefault("runtime", "python twin")
        record.setdefault("parameters", dataclasses.asdict(self.params))
        record["speed"] = self.speed
        return record

    def _on_info(self, query: zenoh.Query) -> None:
        query.reply(self.keys["info"], json.dumps(self.info()))

    # -- the loop -----------------------------------------------------------------------------
    def _run(self) -> None:
        period_s = self.params.firmware.period_s / self.speed
        start = time.monotonic()
        k = 0
        while not self._stop.is_set():
            deadline = start + k * period_s
            now = time.monotonic()
            if deadline > now and self._stop.wait(deadline - now):
                break
            now = time.monotonic()
            if now - deadline > MAX_BACKLOG_S:
                start = now - k * period_s
                deadline = now
                self.rebases += 1
            self._lateness.append(now - deadline)
            with self._lock:
                downlink, truth = self.vehicle.step()
            if downlink:
                self._down.put(downlink)
            self._truth.put(json.dumps(truth))
            self.ticks += 1
            k += 1

    def lateness_s(self) -> np.ndarray:
        """How late each recent tick started after its deadline [s] (up to a minute's worth)."""
        return np.array(self._lateness)
