"""Serve a SimBus on a pseudo-terminal: clients open the slave path (e.g. /dev/pts/7) like a USB adapter.

The slave is put in raw mode right away (a fresh pty echoes) and the server keeps its own slave fd
open, so clients can close and reopen the port. The client's baud rate is read from the slave's
termios settings (pyserial sets it), so a servo answers only at its own baud rate.
"""
from __future__ import annotations

import errno
import os
import select
import termios
import threading
import traceback
import tty

from firmware_sim.bus import SimBus
from firmware_sim.transport_base import BusServer

_BAUDS = {getattr(termios, f"B{b}"): b for b in (
    4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000,
    1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000) if hasattr(termios, f"B{b}")}
_FETCH = 4096


class PtyServer(BusServer):
    """A running pty server; ``path`` is the device to open, ``close()`` stops it."""

    def __init__(self, bus: SimBus, check_baud: bool = True) -> None:
        self.bus = bus
        self.check_baud = check_baud
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        attrs = termios.tcgetattr(self._slave)
        attrs[4] = attrs[5] = termios.B1000000 if hasattr(termios, "B1000000") else attrs[4]
        termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        self._serving = -1               # the serving thread's ident, once it runs
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._serve(f"firmware_sim-pty-{self.path}")

    def _notify(self) -> None:
        if threading.get_ident() == self._serving:
            return                       # replies to our own write: the loop looks at the queue next anyway
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass

    def _host_baud(self) -> int | None:
        if not self.check_baud:
            return None
        try:
            speed = termios.tcgetattr(self._slave)[5]
        except termios.error:
            return None
        return _BAUDS.get(speed)

    def _run(self) -> None:
        self._serving = threading.get_ident()
        bus, ep = self.bus, self._ep
        pending = b""
        while not self._closed and not bus.closed:
            timeout = 0.5
            nxt = bus.next_delivery(ep)
            if pending:
                timeout = 0.001
            elif nxt is not None:
                timeout = min(0.5, max(0.0, nxt - bus.now()))
            wlist = [self._master] if pending else []
            try:
                r, w, _ = select.select([self._master, self._wake_r], wlist, [], timeout)
            except (OSError, ValueError):
                break
            if self._wake_r in r:
                try:
                    while os.read(self._wake_r, 512):
                        pass
                except BlockingIOError:
                    pass
                except OSError:
                    break
            if self._master in r:
                try:
                    data = os.read(self._master, _FETCH)
                except BlockingIOError:
                    data = b""
                except OSError as exc:
                    if exc.errno == errno.EIO:
                        data = b""
                    else:
                        break
                if data:
                    try:
                        bus.host_write(ep, data, self._host_baud())
                    except Exception:        # noqa: BLE001 - the server must outlive a bad packet
                        if bus.closed:
                            break
                        traceback.print_exc()
            if not bus.closed:
                pending = (pending + bus.read(ep, 1 << 16))[-(1 << 16):]   # nobody reading: keep 64 KiB
            if pending:
                try:
                    n = os.write(self._master, pending)
                    pending = pending[n:]
                except BlockingIOError:
                    pass
                except OSError:
                    pending = b""

    def _release(self) -> None:
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
