"""What the pty and TCP servers share: attaching to the bus, the serving thread, an idempotent close."""
from __future__ import annotations

import threading

from firmware_sim.bus import SimBus


class BusServer:
    """Serves a ``SimBus`` on some byte stream from a thread; subclasses implement ``_run`` (the loop),
    ``_notify`` (wake the loop: called by the bus when replies are due) and ``_release`` (close their own
    file descriptors or sockets)."""

    bus: SimBus

    def _serve(self, thread_name: str) -> None:
        """Attach to the bus and start the serving thread (the last step of a subclass's ``__init__``)."""
        self._closed = False
        self._ep = self.bus.attach(self._notify, batch=True)
        self._thread = threading.Thread(target=self._run, name=thread_name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        raise NotImplementedError

    def _notify(self) -> None:
        raise NotImplementedError

    def _release(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Stop serving and release the transport (idempotent). The bus stays open."""
        if self._closed:
            return
        self._closed = True
        self._notify()
        self._thread.join(timeout=2.0)
        self.bus.detach(self._ep)
        self._release()

    def __enter__(self) -> "BusServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
