"""What each firmware can do, as data: one table the station, page, simulator and CLI consult.

PROTOCOL.md describes two flight programs on the wire: the thesis's (A.4 as written) and
``v2`` (this project's sketch in ``firmware/``). A third name, ``avr``, is the v2 sketch itself
compiled for the ATmega2560 and run in simavr: the same wire behaviour, another simulator.
Code asks a capability (``capabilities(name).has_arm``) instead of comparing names, so a new
firmware is one more row here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from quadgs.protocol.errors import ProtocolError

#: A firmware the ground station can talk to (what a vehicle says it runs).
WireFirmware = Literal["thesis", "v2"]
#: A firmware a simulated vehicle can run.
FirmwareName = Literal["thesis", "v2", "avr"]
#: What a remote vehicle's ``info`` says it runs, shown as received: a bridge says
#: ``unknown``, and a vehicle's reply is not trusted to be a name of :data:`TABLE`.
ReportedFirmware = str


@dataclass(frozen=True)
class Firmware:
    """One firmware's behaviour on the link (PROTOCOL.md).

    Attributes
    ----------
    name : str
        Its name on the command line and in recordings.
    wire : str
        The protocol it speaks (``avr`` speaks ``v2``).
    has_kill : bool
        ``VAR 4 = 0`` stops the motors, latched until ARM. Without it KILL can only command
        the stick-down height.
    has_arm : bool
        The motors wait for ``VAR 4 = 1`` (with the height stick down); without it they run
        from power-on.
    has_heartbeat : bool
        ``VAR 5`` exists, and its silence lands the vehicle (the failsafe).
    telemetry_settable : bool
        ``VAR 6`` (profile) and ``VAR 7`` (divider) exist.
    profiles : tuple of str
        The telemetry profiles it can send (the page offers them in this order).
    packets_per_tick : int or None
        Uplink packets it reads per 20 ms tick (``None``: every complete one).
    roll_sets_pitch : bool
        A roll packet also sets the pitch setpoint (the thesis's missing ``break``).
    simulator : str
        What runs it when simulated: ``twin`` (``simulator.firmware``) or ``simavr``.
    """

    name: FirmwareName
    wire: WireFirmware
    has_kill: bool
    has_arm: bool
    has_heartbeat: bool
    telemetry_settable: bool
    profiles: tuple[str, ...]
    packets_per_tick: int | None
    roll_sets_pitch: bool
    simulator: Literal["twin", "simavr"]


_V2 = Firmware(
    name="v2",
    wire="v2",
    has_kill=True,
    has_arm=True,
    has_heartbeat=True,
    telemetry_settable=True,
    profiles=("full", "basic"),
    packets_per_tick=None,
    roll_sets_pitch=False,
    simulator="twin",
)

TABLE: dict[FirmwareName, Firmware] = {
    "thesis": Firmware(
        name="thesis",
        wire="thesis",
        has_kill=False,
        has_arm=False,
        has_heartbeat=False,
        telemetry_settable=False,
        profiles=("basic",),
        packets_per_tick=1,
        roll_sets_pitch=True,
        simulator="twin",
    ),
    "v2": _V2,
    "avr": replace(_V2, name="avr", simulator="simavr"),
}

#: Firmwares the ground station talks to, in the order the CLI offers them.
WIRE_FIRMWARES: tuple[WireFirmware, ...] = ("v2", "thesis")
#: Firmwares the firmware twin implements (``simulator.firmware``), in its kind order.
TWIN_FIRMWARES: tuple[FirmwareName, ...] = tuple(
    n for n, f in TABLE.items() if f.simulator == "twin"
)
#: Firmwares a simulated vehicle can run, in the order the CLI offers them.
VEHICLE_FIRMWARES: tuple[FirmwareName, ...] = ("v2", "thesis", "avr")


def capabilities(name: str) -> Firmware:
    """The table row of firmware ``name``.

    Raises
    ------
    ProtocolError
        ``name`` is not a firmware of :data:`TABLE` (the message lists them).
    """
    try:
        return TABLE[name]
    except KeyError:
        known = ", ".join(TABLE)
        raise ProtocolError(f"unknown firmware {name!r} (known: {known})") from None
