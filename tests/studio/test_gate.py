"""The token gate's request check, and its relay against a plain HTTP server (no browser, no viser)."""
from __future__ import annotations

import http.server
import threading
import urllib.error
import urllib.request

import pytest

from puppet.studio.app import host_warning
from puppet.studio.gate import COOKIE, TokenGate, request_token


def head(target: str, *headers: str) -> bytes:
    return ("\r\n".join([f"GET {target} HTTP/1.1", "Host: x", *headers]) + "\r\n\r\n").encode()


def test_the_token_is_read_from_the_cookie_or_the_url():
    assert request_token(head("/?token=abc")) == ("abc", True)
    assert request_token(head("/?a=1&token=abc&fixedDpr=0.6")) == ("abc", True)
    assert request_token(head("/assets/x.js", f"Cookie: other=1; {COOKIE}=abc")) == ("abc", False)
    assert request_token(head("/")) == (None, False)
    assert request_token(b"garbage") == (None, False)
    gate = TokenGate("127.0.0.1", 0, 1, "abc")
    assert gate.admits(head("/?token=abc")) == (True, True)
    assert gate.admits(head("/", f"Cookie: {COOKIE}=abc")) == (True, False)
    assert gate.admits(head("/?token=abd")) == (False, False)
    assert gate.admits(head("/?token=")) == (False, False)


def test_only_loopback_is_quiet():
    assert host_warning("127.0.0.1") is None and host_warning("localhost") is None
    assert "anyone who can reach this machine" in (host_warning("0.0.0.0") or "")


@pytest.fixture
def backend():
    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 - the stdlib's name
            body = f"path={self.path}".encode()
            self.send_response(200)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()


def test_the_gate_relays_admitted_requests_and_refuses_the_rest(backend):
    gate = TokenGate("127.0.0.1", 0, backend, "tok")
    gate.start()
    try:
        base = f"http://127.0.0.1:{gate.port}"
        with urllib.request.urlopen(base + "/page?token=tok", timeout=10) as r:
            assert r.read() == b"path=/page?token=tok"
            cookie = r.headers["Set-Cookie"]
        assert cookie.startswith(f"{COOKIE}=tok;") and "HttpOnly" in cookie
        req = urllib.request.Request(base + "/asset.js", headers={"Cookie": f"{COOKIE}=tok"})
        with urllib.request.urlopen(req, timeout=10) as r:
            assert r.read() == b"path=/asset.js" and r.headers.get("Set-Cookie") is None
        for bad in ("/asset.js", "/?token=nope"):
            with pytest.raises(urllib.error.HTTPError) as err:
                urllib.request.urlopen(base + bad, timeout=10)
            assert err.value.code == 403
        assert gate.refused == 2
    finally:
        gate.stop()
