"""The page refuses foreign pages: Origin, Host (DNS rebinding) and the token beyond loopback.

Against the installed viser's real server on a free loopback port, with raw HTTP and
websocket handshakes (so each header is exactly what an attacker's browser would send) and
real chromium for the cross-site page. These tests also fail if viser changes so that
:func:`web_guard.protect` no longer finds its websocket server (it raises GuardError).
"""

from __future__ import annotations

import base64
import http.server
import os
import shutil
import socket
import threading
import time

import pytest
import viser

from quadgs.groundstation.web_guard import Guard, judge, policy_for, protect
from tests.gs_support import CHROMIUM, free_port, launch_chromium


def _request(port: int, headers: dict[str, str], path: str = "/", websocket: bool = True) -> str:
    """Send one request by hand; the status line and headers of the reply."""
    lines = [f"GET {path} HTTP/1.1"]
    if websocket:
        key = base64.b64encode(os.urandom(16)).decode()
        headers = {
            "Upgrade": "websocket",
            "Connection": "Upgrade",
            "Sec-WebSocket-Key": key,
            "Sec-WebSocket-Version": "13",
            "Sec-WebSocket-Protocol": f"viser-v{viser.__version__}",
            **headers,
        }
    lines += [f"{k}: {v}" for k, v in headers.items()]
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        reply = b""
        while b"\r\n\r\n" not in reply:
            chunk = sock.recv(4096)
            if not chunk:
                break
            reply += chunk
    return reply.split(b"\r\n\r\n")[0].decode("latin-1")


@pytest.fixture(scope="module")
def served():
    """A viser server on loopback, guarded as quadgs guards it: (server, port, guard)."""
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    server.gui.add_button("guarded")
    guard = protect(server, "127.0.0.1", port)
    yield server, port, guard
    server.stop()


def test_own_page_and_websocket_pass(served):
    _, port, _ = served
    own = {"Host": f"127.0.0.1:{port}", "Origin": f"http://127.0.0.1:{port}"}
    assert _request(port, own).startswith("HTTP/1.1 101")
    assert _request(port, {"Host": f"localhost:{port}"}, websocket=False).startswith("HTTP/1.1 200")


@pytest.mark.parametrize(
    "headers",
    [
        {"Origin": "http://evil.example"},  # a cross-site websocket
        {"Origin": "http://127.0.0.1:1"},  # another local service's page
        {"Origin": "null"},  # a sandboxed frame or a file:// page
    ],
)
def test_a_foreign_origin_is_refused(served, headers):
    _, port, _ = served
    reply = _request(port, {"Host": f"127.0.0.1:{port}", **headers})
    assert reply.startswith("HTTP/1.1 403"), reply


@pytest.mark.parametrize("websocket", [True, False])
def test_a_rebound_host_is_refused(served, websocket):
    _, port, _ = served
    # DNS rebinding: the attacker's name now resolves here; the page is "same-origin" to it.
    rebound = {"Host": f"evil.example:{port}", "Origin": f"http://evil.example:{port}"}
    assert _request(port, rebound, websocket=websocket).startswith("HTTP/1.1 403")
    no_origin = {"Host": f"evil.example:{port}"}
    assert _request(port, no_origin, websocket=websocket).startswith("HTTP/1.1 403")


def test_beyond_loopback_a_token_is_needed_and_a_cookie_carries_it(served):
    server, port, _ = served
    # The policy of a page bound to every interface, on the same real server.
    guard = protect(server, "0.0.0.0", port, token="s3cret-token")
    try:
        host = {"Host": f"127.0.0.1:{port}"}
        assert _request(port, host, websocket=False).startswith("HTTP/1.1 401")
        assert _request(port, host).startswith("HTTP/1.1 401")
        assert _request(port, host, "/?token=wrong", websocket=False).startswith("HTTP/1.1 401")
        first = _request(port, host, "/?token=s3cret-token", websocket=False)
        assert first.startswith("HTTP/1.1 200")
        cookie = next(h for h in first.split("\r\n") if h.lower().startswith("set-cookie"))
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        jar = {"Cookie": cookie.split(":", 1)[1].split(";")[0].strip()}
        assert _request(port, {**host, **jar}).startswith("HTTP/1.1 101")
        assert guard.url == f"http://0.0.0.0:{port}/?token=s3cret-token"
    finally:
        # Back to the loopback policy for the other tests of the module.
        protect(server, "127.0.0.1", port)


def test_a_bare_probe_logs_one_line_without_traceback(served, caplog):
    _, port, _ = served
    with socket.create_connection(("127.0.0.1", port), timeout=5):
        pass
    deadline = time.monotonic() + 10.0
    while not any(r.name.startswith("websockets") for r in caplog.records):
        assert time.monotonic() < deadline, "the probe was never logged"
        time.sleep(0.02)
    records = [r for r in caplog.records if r.name.startswith("websockets")]
    assert [r.getMessage().count("\n") for r in records] == [0], records
    assert "without a valid request" in records[0].getMessage()
    assert records[0].exc_info is None and records[0].levelname == "WARNING"


def test_policy_table():
    loop = policy_for("127.0.0.1", 8080)
    wide = policy_for("0.0.0.0", 8080, token="t")
    cases = [
        (loop, {"Host": "127.0.0.1:8080"}, True),
        (loop, {"Host": "localhost:8080", "Origin": "http://localhost:8080"}, True),
        (loop, {"Host": "127.0.0.1:8081"}, False),
        (loop, {"Host": "127.0.0.1:8080", "Origin": "https://127.0.0.1:8080"}, False),
        (loop, {"Host": "192.168.1.5:8080"}, False),
        (loop, {}, False),
        (wide, {"Host": "192.168.1.5:8080", "Cookie": "quadgs_token_8080=t"}, True),
        (wide, {"Host": "evil.example:8080", "Cookie": "quadgs_token_8080=t"}, False),
        (wide, {"Host": "192.168.1.5:8080", "Cookie": "quadgs_token_8081=t"}, False),
        (wide, {"Host": "192.168.1.5:8080", "Cookie": "quadgs_token_8080=x"}, False),
    ]
    for policy, headers, ok in cases:
        assert judge(policy, "/", headers).ok is ok, headers
    assert Guard(loop, "127.0.0.1").url == "http://127.0.0.1:8080"


@pytest.mark.browser
@pytest.mark.skipif(shutil.which(CHROMIUM) is None, reason="needs Debian's chromium")
def test_a_foreign_page_in_chromium_cannot_open_the_websocket(served):
    playwright_api = pytest.importorskip("playwright.sync_api")
    server, port, _ = served
    script = f"""<!doctype html><title>waiting</title><script>
    const ws = new WebSocket("ws://127.0.0.1:{port}/", ["viser-v{viser.__version__}"]);
    ws.onopen = () => {{ document.title = "opened"; }};
    ws.onerror = () => {{ document.title = "refused"; }};
    </script>"""

    class Evil(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            body = script.encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    evil = http.server.HTTPServer(("127.0.0.1", 0), Evil)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    try:
        with playwright_api.sync_playwright() as p:
            browser = launch_chromium(p)
            try:
                page = browser.new_page()
                page.goto(f"http://127.0.0.1:{evil.server_address[1]}/")
                page.wait_for_function("document.title !== 'waiting'", timeout=20_000)
                assert page.title() == "refused"
                # The dashboard's own page in the same browser still connects.
                own = browser.new_page()
                own.goto(f"http://127.0.0.1:{port}/")
                own.get_by_role("button", name="guarded").wait_for(timeout=30_000)
                own.close()
                # Beyond loopback: the printed URL's token, then the cookie, carry the page
                # and its websocket (the button is drawn only once the websocket is up).
                protect(server, "0.0.0.0", port, token="browser-token")
                try:
                    bare = browser.new_page()
                    reply = bare.goto(f"http://127.0.0.1:{port}/")
                    assert reply is not None and reply.status == 401
                    bare.close()
                    tokened = browser.new_page()
                    tokened.goto(f"http://127.0.0.1:{port}/?token=browser-token")
                    tokened.get_by_role("button", name="guarded").wait_for(timeout=30_000)
                finally:
                    protect(server, "127.0.0.1", port)
            finally:
                browser.close()
    finally:
        evil.shutdown()
