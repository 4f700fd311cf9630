"""A token gate in front of the studio's web server (viser has no hook to refuse a connection).

The gate listens on the public address; viser listens on 127.0.0.1 on a free port behind it. Every TCP
connection's first HTTP request (the page, its assets, the WebSocket upgrade) must carry the token, either
as ``?token=T`` in the URL or as the ``puppet_studio_token`` cookie the gate sets on the first request that
had it (the page's script and style files are fetched without the query string). A request without it gets
``403 Forbidden`` and never reaches viser; the rest of an admitted connection is relayed byte for byte.
"""
from __future__ import annotations

import asyncio
import hmac
import threading
import urllib.parse
from http.cookies import CookieError, SimpleCookie

#: the cookie that carries the token after the first admitted request
COOKIE = "puppet_studio_token"
#: the longest request head the gate reads [bytes]
MAX_HEAD = 64 * 1024
#: how long a client may take to send its request head [s]
HEAD_TIMEOUT = 10.0

FORBIDDEN = (b"HTTP/1.1 403 Forbidden\r\nContent-Type: text/plain; charset=utf-8\r\nConnection: close\r\n"
             b"Content-Length: %d\r\n\r\n%s")
FORBIDDEN_TEXT = (b"puppet studio: this server needs its token. Open the URL `puppet studio` printed "
                  b"(it ends in ?token=...).\n")


def request_token(head: bytes) -> tuple[str | None, bool]:
    """(token found in the request head, whether it came from the URL rather than the cookie)."""
    try:
        text = head.decode("latin-1")
        line, *headers = text.split("\r\n")
        target = line.split(" ")[1]
    except (IndexError, UnicodeDecodeError):
        return None, False
    query = urllib.parse.parse_qs(urllib.parse.urlsplit(target).query)
    for h in headers:
        name, _, value = h.partition(":")
        if name.strip().lower() == "cookie":
            try:
                c = SimpleCookie(value.strip())
            except CookieError:
                continue
            if COOKIE in c:
                return c[COOKIE].value, False
    if "token" in query:
        return query["token"][0], True
    return None, False


class TokenGate:
    """Relay ``host:port`` to ``127.0.0.1:backend_port`` for requests that carry ``token``.

    ``port`` 0 picks a free port (``self.port`` after ``start``). Runs its own event loop in a thread."""

    def __init__(self, host: str, port: int, backend_port: int, token: str) -> None:
        self.host, self.port, self.backend_port = host, int(port), int(backend_port)
        self._token = token.encode()
        self._loop = asyncio.new_event_loop()
        self._server: asyncio.AbstractServer | None = None
        self._thread: threading.Thread | None = None
        self.refused = 0

    def admits(self, head: bytes) -> tuple[bool, bool]:
        """(whether the request head carries the token, whether to set the cookie in the reply)."""
        tok, from_url = request_token(head)
        ok = tok is not None and hmac.compare_digest(tok.encode(), self._token)
        return ok, ok and from_url

    def start(self) -> None:
        """Bind and serve in a background thread (``OSError`` when the address is taken)."""
        ready = threading.Event()
        failure: list[BaseException] = []

        def run() -> None:
            asyncio.set_event_loop(self._loop)
            try:
                self._server = self._loop.run_until_complete(
                    asyncio.start_server(self._handle, self.host, self.port, limit=MAX_HEAD))
                self.port = self._server.sockets[0].getsockname()[1]
            except BaseException as exc:  # noqa: BLE001 - handed to the starting thread
                failure.append(exc)
                ready.set()
                return
            ready.set()
            self._loop.run_forever()

        self._thread = threading.Thread(target=run, name="puppet-studio-gate", daemon=True)
        self._thread.start()
        ready.wait(10.0)
        if failure:
            raise failure[0]

    def stop(self) -> None:
        """Stop listening and end the relays."""
        if self._thread is None:
            return

        async def shutdown() -> None:
            if self._server is not None:
                self._server.close()
            for task in asyncio.all_tasks():
                if task is not asyncio.current_task():
                    task.cancel()
            self._loop.stop()

        asyncio.run_coroutine_threadsafe(shutdown(), self._loop)
        self._thread.join(5.0)
        self._thread = None

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), HEAD_TIMEOUT)
        except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, asyncio.TimeoutError, OSError):
            writer.close()
            return
        ok, set_cookie = self.admits(head)
        if not ok:
            self.refused += 1
            writer.write(FORBIDDEN % (len(FORBIDDEN_TEXT), FORBIDDEN_TEXT))
            await self._close(writer)
            return
        try:
            b_reader, b_writer = await asyncio.open_connection("127.0.0.1", self.backend_port, limit=MAX_HEAD)
        except OSError:
            writer.write(b"HTTP/1.1 502 Bad Gateway\r\nContent-Length: 0\r\nConnection: close\r\n\r\n")
            await self._close(writer)
            return
        b_writer.write(head)
        if set_cookie:
            try:
                reply = await b_reader.readuntil(b"\r\n\r\n")
            except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, OSError):
                await self._close(writer)
                await self._close(b_writer)
                return
            cookie = f"Set-Cookie: {COOKIE}={self._token.decode()}; Path=/; HttpOnly; SameSite=Strict\r\n"
            first_line_end = reply.index(b"\r\n") + 2
            writer.write(reply[:first_line_end] + cookie.encode() + reply[first_line_end:])
        await asyncio.gather(self._pipe(reader, b_writer), self._pipe(b_reader, writer))

    @staticmethod
    async def _pipe(src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
        try:
            while True:
                data = await src.read(65536)
                if not data:
                    break
                dst.write(data)
                await dst.drain()
        except (OSError, asyncio.CancelledError):
            pass
        finally:
            await TokenGate._close(dst)

    @staticmethod
    async def _close(w: asyncio.StreamWriter) -> None:
        try:
            w.close()
            await w.wait_closed()
        except (OSError, asyncio.CancelledError):
            pass
