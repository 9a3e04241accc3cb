"""Processes of the fleet test, run inside network namespaces (``ip netns exec``).

``python fleet_support.py vehicles ROUTER ID...``: simulated vehicles that connect to ROUTER;
every 0.1 s a JSON line with each one's armed and failsafe state and height.

``python fleet_support.py stations ROUTER N``: N station sessions, each with its own
:class:`~quadgs.groundstation.fleet.Fleet`; every 0.1 s a JSON line with every station's rows.
A line ``fly ID ...`` on stdin makes the first station arm those vehicles and hold them at
0.5 m (a height packet every 0.1 s, as a dashboard's sticks do); ``killall K`` makes station K
press KILL ALL (the first station stops holding then).

``python fleet_support.py claim ENDPOINT VEHICLE NAME``: one station named NAME that claims
VEHICLE and prints a JSON line with the vehicle's answer, then holds it until killed (the
crash test kills it with SIGKILL).

All run until stdin closes.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import threading
import time

import zenoh

from quadgs.groundstation.fleet import Fleet
from quadgs.protocol.links.zenoh_keys import uplink_key, zenoh_config
from quadgs.protocol.uplink import Var, encode, height_ref_to_value
from quadgs.simulator import firmware as fw
from quadgs.simulator.service import VehicleService

PERIOD_S = 0.1
#: How long ``fly`` waits for the vehicle's uplink subscriber before the ARM [s].
MATCH_TIMEOUT_S = 3.0
HOLD = encode(Var.HEIGHT, height_ref_to_value(0.5))


def _wait_matching(publisher: zenoh.Publisher, timeout_s: float) -> bool:
    """Whether a subscriber matched ``publisher`` within ``timeout_s`` [s]."""
    deadline = time.monotonic() + timeout_s
    while not publisher.matching_status.matching:
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def _emit(record: dict) -> None:
    print(json.dumps(record), flush=True)


def run_vehicles(router: str, ids: list[str]) -> None:
    services = [VehicleService(vid, listen=None, connect=router).start() for vid in ids]
    done = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
    try:
        while not done.wait(PERIOD_S):
            state = {}
            for service in services:
                firmware_state = service.vehicle.firmware_state
                state[service.vehicle_id] = {
                    "armed": bool(fw.firmware_armed(firmware_state)),
                    "failsafe": bool(fw.firmware_failsafe_active(firmware_state)),
                    "ticks": service.ticks,
                }
            _emit({"t": time.monotonic(), "vehicles": state})
    finally:
        for service in services:
            service.stop()


def run_stations(router: str, count: int) -> None:
    sessions = [zenoh.open(zenoh_config(connect=router, role="station")) for _ in range(count)]
    fleets = [Fleet(session) for session in sessions]
    flying: list[zenoh.Publisher] = []
    lock = threading.Lock()
    done = threading.Event()

    def read_commands() -> None:
        for line in sys.stdin:
            words = line.split()
            if words and words[0] == "fly":
                publishers = [sessions[0].declare_publisher(uplink_key(v)) for v in words[1:]]
                for publisher in publishers:
                    # The ARM goes once: a put before the route to the vehicle's subscriber
                    # is known is lost (about half the time), and the vehicle never arms.
                    _wait_matching(publisher, MATCH_TIMEOUT_S)
                    publisher.put(encode(Var.HEIGHT, 254) + encode(Var.MOTORS, 1) + HOLD)
                with lock:
                    flying.extend(publishers)
            elif words and words[0] == "killall":
                with lock:
                    flying.clear()
                fleets[int(words[1])].kill_all()
        done.set()

    threading.Thread(target=read_commands, daemon=True).start()
    try:
        while not done.wait(PERIOD_S):
            with lock:
                for publisher in flying:
                    publisher.put(HOLD)
            rows = [[dataclasses.asdict(row) for row in fleet.rows()] for fleet in fleets]
            _emit({"t": time.monotonic(), "stations": rows})
    finally:
        for fleet in fleets:
            fleet.close()
        for session in sessions:
            session.close()


def run_claim(endpoint: str, vehicle_id: str, name: str) -> None:
    from quadgs.protocol.links import LinkState, ZenohLink

    link = ZenohLink(endpoint, vehicle_id, station=name)
    link.open()
    try:
        link.wait_for_state(LinkState.UP, 10.0)
        reply = link.claim()
        _emit({"granted": None if reply is None else reply.granted, "t": time.monotonic()})
        sys.stdin.read()
    finally:
        link.close()


if __name__ == "__main__":
    kind, router_endpoint, *rest = sys.argv[1:]
    if kind == "claim":
        run_claim(router_endpoint, *rest)
    elif kind == "vehicles":
        run_vehicles(router_endpoint, rest)
    else:
        run_stations(router_endpoint, int(rest[0]))
