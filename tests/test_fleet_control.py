"""One controller per vehicle across stations, over real zenoh sessions (issue 15, item 1).

A router on loopback (a Python session in router mode, as ``quadgs router`` runs it), one
simulated vehicle and two stations connected to it, every session authenticated as its role:
station A flies; B's setpoints are dropped at the vehicle and its KILL is not; B takes over
explicitly and A hears it lost control; a station that crashes holding the vehicle releases
it within the lease.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from quadgs.groundstation.fleet import Fleet
from quadgs.groundstation.recorder import FlightRecorder
from quadgs.groundstation.station import Station, StationConfig
from quadgs.protocol.links import LinkState, ZenohLink
from quadgs.protocol.links.zenoh_control import ControlAuthority, ControlClaim
from quadgs.protocol.links.zenoh_keys import alive_key, control_key, controller_key
from quadgs.protocol.links.zenoh_tls import tls_settings
from quadgs.protocol.links.zenoh_trust import load_trust
from quadgs.protocol.uplink import Var, encode, height_ref_to_value
from quadgs.simulator.service import VehicleService
from tests.conftest import free_tcp_port
from tests.net_support import StallingProxy

ROOT = Path(__file__).resolve().parents[1]
SUPPORT = str(ROOT / "tests" / "fleet_support.py")
VEHICLE = "v0"


def wait_until(predicate, timeout_s: float) -> float | None:
    """Seconds until ``predicate()`` held, or None after ``timeout_s``."""
    start = time.monotonic()
    while not predicate():
        if time.monotonic() - start > timeout_s:
            return None
        time.sleep(0.005)
    return time.monotonic() - start


@pytest.fixture
def router(zenoh_sessions):
    """Two routers joined over ``tls/`` as docs/fleet.md lays them out: ``(air, ground)``.

    Vehicles connect to "air" and stations to "ground" (the last test puts a station on "air"
    too); a router that joined another over plain ``tcp/`` cannot name it to its access
    control (docs/fleet.md).
    """
    tls_settings(load_trust().users_file.parent, "router")  # certificates made once, up front
    air, ground = (f"tcp/127.0.0.1:{free_tcp_port()}" for _ in range(2))
    across = f"tls/127.0.0.1:{free_tcp_port()}"
    zenoh_sessions(listen=[air, across], mode="router", role="router")
    zenoh_sessions(listen=ground, connect=across, mode="router", role="router")
    return air, ground


@pytest.fixture
def vehicle(router):
    service = VehicleService(VEHICLE, listen=None, connect=router[0]).start()
    yield service
    service.stop()


def station(router: tuple[str, str], name: str) -> Station:
    link = ZenohLink(router[1], VEHICLE, station=name)
    started = Station(link, StationConfig(source="zenoh", vehicle_id=VEHICLE))
    started.start()
    assert link.wait_for_state(LinkState.UP, 10.0), f"station {name} never saw {VEHICLE}"
    return started


def holders(fleet: Fleet) -> dict[str, str | None]:
    return {row.vehicle_id: row.holder for row in fleet.rows()}


def latest(st: Station, field: str) -> float | None:
    values = st.window(0.3)[field]
    return float(values[-1]) if len(values) else None


def fly_at(st: Station, height_m: float) -> None:
    st.set_sticks(height_ref_m=0.0)
    assert st.arm().accepted
    assert wait_until(lambda: st.status().armed, 5.0) is not None, "the vehicle did not arm"
    st.set_sticks(height_ref_m=height_m)


@pytest.mark.timeout(60)
def test_one_station_flies_the_other_only_kills_until_it_takes_over(
    router, vehicle, zenoh_sessions
):
    a, b = station(router, "A"), station(router, "B")
    heard: list[str | None] = []
    try:
        # A third station only listens to who holds the vehicle. A client: its router relays
        # to it what any session on that router puts, B's forged announcement below included
        # if the access control let it in (two peers of one router do not meet).
        listener = zenoh_sessions(connect=router[1], mode="client", role="station")
        watcher = ControlClaim(listener, VEHICLE, "watcher", heard.append)
        a.pilot_present(True)
        # Generous: on a loaded machine the vehicle's token may drop once here and come back
        # (its lease, then a reconnection), and A claims it again when it does.
        assert wait_until(lambda: vehicle.control.holder == "A", 10.0) is not None
        fly_at(a, 0.5)
        assert wait_until(lambda: latest(a, "z_ref") == pytest.approx(0.5, abs=0.01), 3.0)
        # A Fleet list that starts now asks who holds the vehicle (announcements tell changes).
        fleet = Fleet(listener)
        assert wait_until(lambda: holders(fleet) == {VEHICLE: "A"}, 5.0) is not None

        # B's own pilot appears: its claim is refused, it watches and streams nothing.
        b.pilot_present(True)
        assert wait_until(lambda: not b.in_control() and not b.status().streaming, 3.0)
        assert b.status().control_holder == "A"
        # Whatever B sends anyway (setpoints, another height) is dropped at the vehicle ...
        dropped = vehicle.control.dropped_packets
        b.link.send(encode(Var.HEIGHT, height_ref_to_value(0.9)) + encode(Var.ROLL, 50))
        assert wait_until(lambda: vehicle.control.dropped_packets >= dropped + 2, 3.0)
        assert latest(a, "z_ref") == pytest.approx(0.5, abs=0.01)
        # ... and a station may not announce a holder: the key is the vehicle's.
        forger = zenoh_sessions(connect=router[1], mode="client", role="station")
        forger.put(controller_key(VEHICLE), json.dumps({"holder": "forged"}))

        # B's KILL goes through although A holds the vehicle.
        b.kill()
        assert wait_until(lambda: a.status().armed is False, 3.0) is not None
        assert vehicle.control.holder == "A"

        # B takes over, explicitly; A hears it at once and stops sending.
        fly_at(a, 0.5)
        assert wait_until(lambda: latest(b, "z_ref") == pytest.approx(0.5, abs=0.01), 3.0)
        taken_at = time.monotonic()
        reply = b.take_control()
        assert reply is not None and reply.granted and "from station A" in reply.reason
        assert wait_until(lambda: not a.in_control(), 3.0) is not None
        lost_s = time.monotonic() - taken_at  # from B's request, its reply included
        assert not a.status().streaming and a.status().control_holder == "B"
        assert any("station B took control" in text for _, text in a.messages)
        # B's sticks start where the vehicle flies (its own were at the floor): it holds.
        sent = b.link.stats().bytes_tx
        assert wait_until(lambda: b.link.stats().bytes_tx > sent + 60, 3.0) is not None
        assert latest(b, "z_ref") == pytest.approx(0.5, abs=0.01)
        b.set_sticks(height_ref_m=0.3)
        assert wait_until(lambda: latest(b, "z_ref") == pytest.approx(0.3, abs=0.01), 3.0)
        assert wait_until(lambda: heard[-1:] == ["B"], 3.0) is not None
        assert "forged" not in heard and heard[0] == "A"
        assert wait_until(lambda: holders(fleet) == {VEHICLE: "B"}, 3.0) is not None
        fleet.close()
        print(f"\ntake-over: A heard it lost control {lost_s * 1e3:.1f} ms after B asked")
        watcher.close()
    finally:
        b.close()
        a.close()


@pytest.mark.timeout(60)
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGSTOP], ids=["killed", "frozen"])
def test_a_station_that_crashes_holding_the_vehicle_releases_it_within_the_lease(
    router, vehicle, how
):
    crashing = subprocess.Popen(
        [sys.executable, SUPPORT, "claim", router[1], VEHICLE, "C"],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    survivor = station(router, "A")
    try:
        line = {}
        reader = threading.Thread(
            target=lambda: line.update(json.loads(crashing.stdout.readline()))
        )
        reader.start()
        reader.join(30.0)
        assert line.get("granted") is True, line
        assert vehicle.control.holder == "C"
        refused = survivor.link.claim()
        assert refused is not None and not refused.granted  # C holds it
        crashing.send_signal(how)  # killed: its connection closes; frozen: its lease runs out
        killed_at = time.monotonic()
        assert wait_until(lambda: vehicle.control.holder is None, 3.0) is not None, (
            "the crashed station's claim was never released"
        )
        released_s = time.monotonic() - killed_at
        reply = survivor.link.claim()  # no take-over needed now
        assert reply is not None and reply.granted
        print(f"\n{how.name}: the claim went {released_s * 1e3:.0f} ms after the signal")
    finally:
        survivor.close()
        if crashing.poll() is None:
            crashing.kill()  # a frozen process dies of SIGKILL too
            crashing.wait()


@pytest.mark.timeout(60)
def test_switching_releases_the_old_vehicle_and_follows_the_new_one(router, vehicle, tmp_path):
    other = VehicleService("v1", listen=None, connect=router[0]).start()
    recorder = FlightRecorder(tmp_path, {"vehicle": VEHICLE, "firmware": "v2"})
    link = ZenohLink(router[1], VEHICLE, station="A")
    a = Station(link, StationConfig(source="zenoh", vehicle_id=VEHICLE), recorder=recorder)
    try:
        a.start()
        assert link.wait_for_state(LinkState.UP, 10.0)
        a.pilot_present(True)
        # Generous: the first claim crosses two routers, one of them over TLS, on a shared
        # machine (the suite runs two files at once), and a link that drops here once is
        # claimed again when it returns.
        assert wait_until(lambda: vehicle.control.holder == "A", 25.0) is not None, a.messages
        recorder.start()
        assert wait_until(lambda: recorder.active_name is not None, 3.0) is not None
        first_file = recorder.active_name

        a.switch_vehicle("v1", "v2")
        assert wait_until(lambda: other.control.holder == "A", 10.0) is not None
        assert vehicle.control.holder is None  # released: its failsafe or another takes over
        sent = other.uplink_bytes
        assert wait_until(lambda: other.uplink_bytes > sent + 30, 3.0) is not None
        assert wait_until(lambda: a.status().lines > 10, 3.0) is not None  # a fresh ring
        assert a.status().vehicle_id == "v1" and link.vehicle_id == "v1"
        # The recording goes on in a new file with the new vehicle's name in its header.
        assert wait_until(lambda: recorder.active_name not in (None, first_file), 3.0)
        assert recorder.meta["vehicle"] == "v1"
    finally:
        a.close()
        other.stop()


@pytest.mark.timeout(60)
def test_a_pilot_the_vehicle_lets_go_of_claims_it_again(router, vehicle, zenoh_sessions):
    """The vehicle drops the flying station while the link stays up (its token lapsed, or a
    claim raced a reconnection; here a release in its name): nobody holds the vehicle, the
    pilot is at the sticks, so the station claims it again. CI met the other outcome: a
    vehicle that named no holder for good while the station streamed to it."""
    a = station(router, "A")
    try:
        a.pilot_present(True)
        assert wait_until(lambda: vehicle.control.holder == "A", 10.0) is not None, a.messages
        other = zenoh_sessions(connect=router[1], mode="client", role="station")
        request = json.dumps({"op": "release", "station": "A"})
        replies = other.get(control_key(VEHICLE), payload=request, timeout=3.0)
        answers = [json.loads(r.ok.payload.to_bytes()) for r in replies if r.ok is not None]
        assert answers and answers[0]["granted"], answers  # the vehicle let go of A

        def claimed_again() -> bool:
            said = any("claiming it again" in text for _, text in a.messages)
            return said and vehicle.control.holder == "A"

        assert wait_until(claimed_again, 10.0) is not None, a.messages
        assert a.in_control()
    finally:
        a.close()


@pytest.mark.timeout(60)
def test_a_claim_the_vehicle_cannot_answer_yet_is_asked_again(router, zenoh_sessions):
    """The vehicle's token reaches the station before its control queryable does (two
    routers still joining as the station starts: CI met it). The first claim goes
    unanswered; the station must ask again rather than take the vehicle for one that does
    not arbitrate, and fly it meanwhile."""
    session = zenoh_sessions(connect=router[0], mode="client", role="vehicle")
    alive = session.liveliness().declare_token(alive_key(VEHICLE))
    a = station(router, "A")
    try:
        a.pilot_present(True)
        time.sleep(1.5)  # the first claim's 1 s passes unanswered
        assert a.in_control()  # a vehicle that has not spoken yet is flown meanwhile
        authority = ControlAuthority(session, VEHICLE, has_kill=True)
        try:
            assert wait_until(lambda: authority.holder == "A", 8.0) is not None, a.messages
            assert wait_until(lambda: a.link.control_holder == "A", 3.0) is not None
        finally:
            authority.close()
    finally:
        a.close()
        alive.undeclare()


@pytest.mark.timeout(60)
def test_a_pilot_cut_off_from_the_vehicle_holds_it_again_when_the_link_returns(router):
    """The vehicle's link to its router starves past its lease: the vehicle drops the
    station's claim and says so while nobody can hear it. Back, the station must not take
    its old word for holding the vehicle: it claims it again (CI met the held-forever case:
    a pilot streaming to a vehicle that named no holder, any station's setpoints passing)."""
    proxy = StallingProxy(int(router[0].rsplit(":", 1)[1]))
    service = VehicleService(VEHICLE, listen=None, connect=proxy.endpoint).start()
    a = station(router, "A")
    try:
        a.pilot_present(True)
        assert wait_until(lambda: service.control.holder == "A", 10.0) is not None
        with proxy.hold():
            assert wait_until(lambda: a.link.state == LinkState.DOWN, 10.0) is not None
        assert wait_until(lambda: a.link.state == LinkState.UP, 10.0) is not None
        assert proxy.connections == 2  # the vehicle reconnected: its lease had run out

        def both_name_a() -> bool:
            return service.control.holder == a.link.control_holder == "A"

        assert wait_until(both_name_a, 5.0) is not None, "the station never claimed it again"
        assert a.in_control()
    finally:
        a.close()
        service.stop()
        proxy.close()


def test_a_station_and_a_vehicle_on_one_router_reach_each_other(router):
    """The layout of one router per host, with a station on the vehicles' host: both only
    connect, so both are the router's clients, and it relays between them (two peers it
    would leave to meet directly, which a vehicle listening nowhere cannot)."""
    air = router[0]
    service = VehicleService("solo", listen=None, connect=air).start()
    try:
        with ZenohLink(air, "solo", station="beside") as link:
            received: list[bytes] = []
            link.set_receiver(received.append)
            assert link.wait_for_state(LinkState.UP, 10.0), "the station never saw the vehicle"
            assert wait_until(lambda: b"\n" in b"".join(received), 5.0) is not None
    finally:
        service.stop()
