"""Serve a SimBus as raw bytes over TCP, like ser2net (``socket://host:port`` in pyserial).

One client at a time; a new connection replaces the previous one. TCP has no baud rate, so every
servo listens whatever its baud_rate register says.
"""
from __future__ import annotations

import select
import socket
import traceback

from firmware_sim.bus import SimBus
from firmware_sim.transport_base import BusServer


class TcpServer(BusServer):
    """A running TCP server; ``address`` is ``(host, port)``, ``url`` the pyserial URL."""

    def __init__(self, bus: SimBus, host: str = "127.0.0.1", port: int = 0) -> None:
        self.bus = bus
        self._sock = socket.create_server((host, port))
        self._sock.setblocking(False)
        self.address = self._sock.getsockname()[:2]
        self.url = f"socket://{self.address[0]}:{self.address[1]}"
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._client: socket.socket | None = None
        self._serve(f"firmware_sim-tcp-{self.address[1]}")

    def _notify(self) -> None:
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass

    def _run(self) -> None:
        bus, ep = self.bus, self._ep
        while not self._closed and not bus.closed:
            socks = [self._sock, self._wake_r] + ([self._client] if self._client else [])
            nxt = bus.next_delivery(ep)
            timeout = 0.5 if nxt is None else min(0.5, max(0.0, nxt - bus.now()))
            try:
                r, _, _ = select.select(socks, [], [], timeout)
            except (OSError, ValueError):
                break
            if self._wake_r in r:
                try:
                    while self._wake_r.recv(512):
                        pass
                except (BlockingIOError, OSError):
                    pass
            if self._sock in r:
                try:
                    conn, _ = self._sock.accept()
                except OSError:
                    conn = None
                if conn is not None:
                    if self._client is not None:
                        self._client.close()
                    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    self._client = conn
                    bus.reset_input(ep)
            if self._client is not None and self._client in r:
                try:
                    data = self._client.recv(4096)
                except OSError:
                    data = b""
                if not data:
                    self._client.close()
                    self._client = None
                elif not bus.closed:
                    try:
                        bus.host_write(ep, data, None)
                    except Exception:        # noqa: BLE001 - the server must outlive a bad packet
                        if bus.closed:
                            break
                        traceback.print_exc()
            if bus.closed:
                break
            out = bus.read(ep, 1 << 16)
            if out and self._client is not None:
                try:
                    self._client.sendall(out)
                except OSError:
                    self._client.close()
                    self._client = None

    def _release(self) -> None:
        for s in (self._client, self._sock, self._wake_r, self._wake_w):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
