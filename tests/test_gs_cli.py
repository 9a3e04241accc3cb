"""``quadgs`` (the dashboard form) on bad input: one line, exit 2, nothing started for nothing."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
import warnings

from tests.gs_support import REPO, free_port


def quadgs(*args: str, timeout_s: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "quadgs.cli", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


def test_a_busy_port_is_one_line_and_exit_2_before_the_vehicle_starts():
    # The simulated vehicle's endpoint is held too: had the vehicle been started before the
    # page, its listen would have failed first and said so ("cannot listen on ...").
    with socket.socket() as busy, socket.socket() as vehicle_endpoint:
        busy.bind(("127.0.0.2", 0))
        busy.listen()
        port = busy.getsockname()[1]
        vehicle_endpoint.bind(("127.0.0.1", 0))
        vehicle_endpoint.listen()
        zport = vehicle_endpoint.getsockname()[1]
        result = quadgs(
            "--host", "127.0.0.2", "--port", str(port), "--sim-listen", f"tcp/127.0.0.1:{zport}"
        )
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert "Traceback" not in result.stderr
    assert lines[0].startswith("quadgs: warning: serving on 127.0.0.2, not 127.0.0.1")
    assert len(lines) == 2, lines
    assert lines[1].startswith(f"quadgs: port {port} on 127.0.0.2 is in use"), lines
    assert "--port" in lines[1], lines
    # Nothing of viser's on the other stream either (its banner, "Server stopped").
    assert result.stdout.strip() == "", result.stdout


def test_a_second_quadgs_on_a_taken_vehicle_endpoint_names_the_flag():
    # The first quadgs's built-in vehicle holds the zenoh endpoint (here: a plain listener).
    with socket.socket() as first:
        first.bind(("127.0.0.1", 0))
        first.listen()
        zport = first.getsockname()[1]
        result = quadgs("--port", str(free_port()), "--sim-listen", f"tcp/127.0.0.1:{zport}")
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"quadgs: cannot listen on tcp/127.0.0.1:{zport}"), lines
    assert "--sim-listen tcp/127.0.0.1:" in lines[0], lines
    assert f"--zenoh tcp/127.0.0.1:{zport}" in lines[0], lines
    # The page it had opened is closed without viser's words on stdout.
    assert "viser" not in result.stdout, result.stdout


def test_record_into_a_file_is_refused_by_name(tmp_path):
    target = tmp_path / "flight.csv"
    target.write_text("not a directory")
    result = quadgs("--record", str(target), "--port", str(free_port()))
    assert result.returncode == 2
    assert result.stderr.strip() == f"quadgs: --record {target} is a file, not a directory"


def test_serial_and_zenoh_together_are_refused():
    result = quadgs("--serial", "/dev/null", "--zenoh", "tcp/127.0.0.1:7447")
    assert result.returncode == 2
    assert "not allowed with argument" in result.stderr


def test_a_missing_serial_device_is_one_line(tmp_path):
    result = quadgs("--serial", str(tmp_path / "ttyNONE"), "--port", str(free_port()))
    assert "Traceback" not in result.stderr
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == f"quadgs: --serial {tmp_path / 'ttyNONE'}: no such device"


def test_a_station_name_that_cannot_be_a_key_is_one_line():
    # A '&' would otherwise start another option of the link's URL.
    result = quadgs("--zenoh", "tcp/127.0.0.1:7447", "--station", "a&vehicle=x")
    assert "Traceback" not in result.stderr
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().startswith("quadgs: station name 'a&vehicle=x' must be letters")


def test_an_update_to_a_tab_that_just_closed_is_not_a_warning_in_the_log():
    # viser's own message buffer of a closed tab, as the pusher meets it when a tab closes
    # while it draws (a race of milliseconds a browser test cannot hit at will).
    from viser import _messages
    from viser.infra._async_message_buffer import AsyncMessageBuffer

    from quadgs.cli.dashboard import _quiet_viser

    loop = asyncio.new_event_loop()
    try:
        closed = AsyncMessageBuffer(loop, persistent_messages=False)
        closed.done = True
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _quiet_viser()
            closed.push(_messages.GuiUpdateMessage("a-handle", {"content": "x"}))
            warnings.warn("any other warning still shows", UserWarning, stacklevel=1)
    finally:
        loop.close()
    assert [str(w.message) for w in caught] == ["any other warning still shows"]
