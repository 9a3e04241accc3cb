"""Links: pyserial over loop:// and a real pty (unplugged and plugged back), zenoh between two
real sessions on loopback, and the URL chooser."""

from __future__ import annotations

import json
import threading
import time

import pytest
import zenoh

from quadgs.protocol.downlink import BasicTelemetry, format_basic, format_full
from quadgs.protocol.errors import LinkError
from quadgs.protocol.links import LinkState, SerialLink, ZenohLink, open_link
from quadgs.protocol.links.zenoh_keys import (
    alive_key,
    downlink_key,
    info_key,
    uplink_key,
    zenoh_config,
)
from quadgs.protocol.links.zenoh_trust import load_trust
from quadgs.protocol.uplink import Var, encode
from tests.conftest import free_tcp_port


class Collector:
    """Gathers what a link's callbacks deliver, with a wait on a condition instead of sleeps."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []
        self.states: list[LinkState] = []
        self.lines: list = []
        self._cond = threading.Condition()

    def data(self, chunk: bytes) -> None:
        with self._cond:
            self.chunks.append(chunk)
            self._cond.notify_all()

    def state(self, state: LinkState) -> None:
        with self._cond:
            self.states.append(state)
            self._cond.notify_all()

    def line(self, line) -> None:
        with self._cond:
            self.lines.append(line)
            self._cond.notify_all()

    @property
    def received(self) -> bytes:
        with self._cond:
            return b"".join(self.chunks)

    def wait_for_bytes(self, n: int, timeout_s: float = 2.0) -> bytes:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while sum(map(len, self.chunks)) < n and time.monotonic() < deadline:
                self._cond.wait(deadline - time.monotonic())
            return b"".join(self.chunks)


def attach(link) -> Collector:
    c = Collector()
    link.set_receiver(c.data)
    link.set_state_listener(c.state)
    link.set_telemetry_receiver(c.line)
    return c


def test_loop_link_echoes_and_counts(tmp_path):
    with SerialLink("loop://", baud=9600) as link:
        c = attach(link)
        assert link.wait_for_state(LinkState.UP, 2.0)
        line = format_basic(0.51, -0.03)
        sent = line + b"garbage\xff\r\n" + encode(Var.ROLL, 127) + encode(Var.PITCH, 127)
        link.send(sent[:5])
        link.send(sent[5:])
        received = c.wait_for_bytes(len(sent))
        stats = link.stats()
    assert received == sent
    assert stats.bytes_tx == stats.bytes_rx == len(received)
    assert stats.packets_tx == 2 + 1  # the 0xff inside the garbage counts as a start byte
    assert stats.accepted["basic"] == 1 and stats.rejected["non_ascii"] == 1
    assert stats.baud == 9600 and 0 < stats.tx_use < 0.1
    assert stats.since_data_line_s is not None and stats.since_data_line_s < 2.0
    assert BasicTelemetry(0.51, -0.03) in c.lines
    assert link.state is LinkState.DOWN and c.states[-1] is LinkState.DOWN  # closed


def test_pty_both_directions_then_unplug_and_replug(pty_device):
    link = SerialLink(str(pty_device.path), baud=115200, reconnect_interval_s=0.05)
    c = attach(link)
    link.open()
    try:
        assert link.wait_for_state(LinkState.UP, 2.0)
        full = format_full([0.0] * 21)
        pty_device.write(full)
        assert c.wait_for_bytes(len(full)) == full
        link.send(encode(Var.HEIGHT, 200))
        assert pty_device.read_exactly(3) == bytes([255, 3, 200])

        t0 = time.monotonic()
        pty_device.unplug()
        assert link.wait_for_state(LinkState.DOWN, 1.0)  # PROTOCOL brief: within 1 s
        down_s = time.monotonic() - t0
        link.send(b"\xff\x01\x02")  # must not raise while the device is gone
        assert link.stats().unsent_bytes == 3

        pty_device.plug()
        assert link.wait_for_state(LinkState.UP, 2.0)
        pty_device.write(b"back\r\n")
        assert c.wait_for_bytes(len(full) + 6).endswith(b"back\r\n")
        link.send(b"\xff\x02\x03")
        assert pty_device.read_exactly(3) == b"\xff\x02\x03"
        assert link.stats().downs == 1 and down_s < 1.0
    finally:
        link.close()
    assert not [t for t in threading.enumerate() if t.name.startswith("serial ")]


def test_absent_device_is_down_and_comes_up_when_it_appears(pty_device):
    pty_device.unplug()
    with SerialLink(str(pty_device.path), reconnect_interval_s=0.05) as link:
        assert link.wait_for_state(LinkState.DOWN, 1.0)
        pty_device.plug()
        assert link.wait_for_state(LinkState.UP, 2.0)


def test_a_broken_callback_is_counted_and_the_link_goes_on():
    with SerialLink("loop://") as link:
        assert link.wait_for_state(LinkState.UP, 2.0)
        calls = []

        def broken(data: bytes) -> None:
            calls.append(data)
            raise RuntimeError("station bug")

        link.set_receiver(broken)
        link.send(b"a")
        deadline = time.monotonic() + 2
        while not calls and time.monotonic() < deadline:
            time.sleep(0.01)
        c = Collector()
        link.set_receiver(c.data)
        link.send(b"b")
        assert c.wait_for_bytes(1) == b"b"
        assert link.stats().callback_errors == 1


@pytest.mark.parametrize(
    ("url", "kind", "detail"),
    [
        ("serial:///dev/ttyUSB0?baud=57600", SerialLink, ("/dev/ttyUSB0", 57600)),
        ("/dev/ttyACM0", SerialLink, ("/dev/ttyACM0", 115200)),
        ("loop://?baud=9600", SerialLink, ("loop://", 9600)),
        ("zenoh://tcp/127.0.0.1:7447?vehicle=q2", ZenohLink, ("tcp/127.0.0.1:7447", "q2")),
        ("zenoh://", ZenohLink, ("tcp/127.0.0.1:7447", "sim")),
    ],
)
def test_open_link_chooses_by_url(url, kind, detail):
    link = open_link(url)
    assert isinstance(link, kind)
    if kind is SerialLink:
        assert (link.port, link.baud) == detail
    else:
        assert (link.endpoint, link.vehicle_id) == detail


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("tcp://x", "unknown kind 'tcp'"),
        ("serial:///dev/x?speed=9600", "unknown option(s) speed"),
        ("serial:///dev/x?baud=fast", "baud must be a positive integer, got 'fast'"),
        ("serial://", "no device"),
        ("zenoh://tcp/127.0.0.1:7447?vehicle=a/b", "vehicle id 'a/b'"),
    ],
)
def test_open_link_refuses_bad_urls(url, message):
    with pytest.raises(LinkError) as caught:
        open_link(url)
    assert message in str(caught.value)


def test_zenoh_config_never_listens_everywhere():
    config = zenoh_config(connect="tcp/127.0.0.1:7447")
    assert json.loads(config.get_json("listen/endpoints")) == []
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    with pytest.raises(LinkError, match="mode 'server'"):
        zenoh_config(mode="server")


class FakeVehicle:
    """The vehicle's side of PROTOCOL.md's keys on a real zenoh session (a ``vehicle`` role
    session: an authenticated station does not talk to anything else)."""

    def __init__(self, session: zenoh.Session, vehicle_id: str) -> None:
        self.session = session
        self.vehicle_id = vehicle_id
        self.uplink = Collector()
        session.declare_subscriber(
            uplink_key(vehicle_id), lambda s: self.uplink.data(s.payload.to_bytes())
        )
        session.declare_queryable(
            info_key(vehicle_id),
            lambda q: q.reply(info_key(vehicle_id), json.dumps({"firmware": "v2"})),
        )
        self.publisher = session.declare_publisher(downlink_key(vehicle_id))
        self.token = session.liveliness().declare_token(alive_key(vehicle_id))


def test_zenoh_link_state_follows_the_liveliness_token(zenoh_sessions, zenoh_endpoint):
    vehicle_session = zenoh_sessions(listen=zenoh_endpoint, role="vehicle")
    link = ZenohLink(zenoh_endpoint, "t1")
    c = attach(link)
    link.open()
    try:
        assert link.state is LinkState.CONNECTING
        vehicle = FakeVehicle(vehicle_session, "t1")
        assert link.wait_for_state(LinkState.UP, 3.0)
        link.send(encode(Var.MOTORS, 1))  # the first put after UP is not lost
        assert vehicle.uplink.wait_for_bytes(3) == encode(Var.MOTORS, 1)
        line = format_full([1.0] * 21)
        vehicle.publisher.put(line[:50])
        vehicle.publisher.put(line[50:])
        assert c.wait_for_bytes(len(line)) == line
        assert link.info() == {"firmware": "v2"}
        assert link.stats().accepted["full"] == 1

        vehicle.token.undeclare()
        assert link.wait_for_state(LinkState.DOWN, 1.0)
        vehicle.token = vehicle_session.liveliness().declare_token(alive_key("t1"))
        assert link.wait_for_state(LinkState.UP, 2.0)
    finally:
        link.close()
    assert c.states == [LinkState.UP, LinkState.DOWN, LinkState.UP, LinkState.DOWN]  # closed


def test_zenoh_link_sees_a_vehicle_session_close_and_another_start(zenoh_sessions, zenoh_endpoint):
    link = ZenohLink(zenoh_endpoint, "t2")
    with link:
        first = zenoh.open(zenoh_config(listen=zenoh_endpoint, role="vehicle"))
        try:
            FakeVehicle(first, "t2")
            assert link.wait_for_state(LinkState.UP, 3.0)
        finally:
            first.close()
        assert link.wait_for_state(LinkState.DOWN, 2.0)
        assert link.info(timeout_s=0.2) is None
        link.send(b"\xff\x01\x02")  # nobody subscribes: counted, not raised
        assert link.stats().unsent_bytes == 3
        FakeVehicle(zenoh_sessions(listen=zenoh_endpoint, role="vehicle"), "t2")
        assert link.wait_for_state(LinkState.UP, 3.0)  # the peer reconnected by itself
        assert link.stats().downs == 1


def test_zenoh_link_ignores_other_vehicles(zenoh_sessions, zenoh_endpoint):
    FakeVehicle(zenoh_sessions(listen=zenoh_endpoint, role="vehicle"), "other")
    with ZenohLink(zenoh_endpoint, "mine") as link:
        assert not link.wait_for_state(LinkState.UP, 0.5)
        assert link.state is LinkState.CONNECTING


def test_conftest_zenoh_fixtures_carry_a_sample(zenoh_pair, zenoh_peer):
    listener, connector, _ = zenoh_pair
    got = Collector()
    listener.declare_subscriber("fixture/test", lambda s: got.data(s.payload.to_bytes()))
    publisher = connector.declare_publisher("fixture/test")
    deadline = time.monotonic() + 3
    while not publisher.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.01)
    publisher.put(b"hello")
    assert got.wait_for_bytes(5) == b"hello"
    session, endpoint = zenoh_peer
    assert endpoint.startswith("tcp/127.0.0.1:") and session.info.zid() is not None


def test_a_role_authenticates_and_a_listener_admits_roles_by_rule(tmp_path):
    station = zenoh_config(connect="tcp/127.0.0.1:7447", role="station")
    auth = json.loads(station.get_json("transport/auth/usrpwd"))
    assert auth["user"] == "quadgs-station" and auth["password"]
    assert auth["dictionary_file"] is None  # a connecting station checks nobody
    assert json.loads(station.get_json("access_control/enabled")) in (None, False)
    vehicle = zenoh_config(listen="tcp/127.0.0.1:7447", role="vehicle")
    users = json.loads(vehicle.get_json("transport/auth/usrpwd/dictionary_file"))
    assert users.endswith("quadgs/zenoh-users")
    acl = json.loads(vehicle.get_json("access_control"))
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert {s["id"] for s in acl["subjects"]} == {"station", "router", "router-tls"}  # no vehicle
    with pytest.raises(LinkError, match="role 'pilot'"):
        zenoh_config(connect="tcp/127.0.0.1:7447", role="pilot")


@pytest.mark.parametrize(
    "endpoint", ["tcp/192.168.1.20:7447", "udp/10.0.0.1:7447", "tcp/[2001:db8::1]:7447"]
)
def test_a_role_refuses_plain_tcp_to_another_host(endpoint):
    with pytest.raises(LinkError, match="leaves this host unencrypted: use tls/"):
        zenoh_config(connect=endpoint, role="station")
    zenoh_config(connect=endpoint)  # a bare session is the caller's business


def test_tls_carries_the_link_and_a_foreign_authority_gets_nothing(
    zenoh_sessions, private_config_home, tmp_path
):
    endpoint = f"tls/127.0.0.1:{free_tcp_port()}"
    vehicle = FakeVehicle(zenoh_sessions(listen=endpoint, role="vehicle"), "t3")
    assert (private_config_home / "quadgs" / "tls" / "node.pem").exists()
    with ZenohLink(endpoint, "t3") as link:
        assert link.wait_for_state(LinkState.UP, 5.0)
        link.send(encode(Var.MOTORS, 0))
        assert vehicle.uplink.wait_for_bytes(3) == encode(Var.MOTORS, 0)
    # The right password but another installation's authority: the handshake fails.
    foreign = tmp_path / "foreign"
    foreign.mkdir(mode=0o700)
    (foreign / "zenoh-users").write_bytes((private_config_home / "quadgs/zenoh-users").read_bytes())
    (foreign / "zenoh-users").chmod(0o600)
    intruder = zenoh.open(zenoh_config(connect=endpoint, role="station", trust=load_trust(foreign)))
    try:
        seen = []
        intruder.liveliness().declare_subscriber(
            alive_key("t3"), lambda s: seen.append(s), history=True
        )
        deadline = time.monotonic() + 1.0  # the real link saw the token in milliseconds
        while not seen and time.monotonic() < deadline:
            time.sleep(0.01)
        assert seen == []
    finally:
        intruder.close()
