"""One background thread with a stop flag: the loop of a link, the SITL vehicle or the lossy proxy.

Its owner creates it, starts it and stops it; the loop polls :attr:`Worker.stopping` at least every
few tens of milliseconds so :meth:`Worker.stop` returns promptly.
"""

from __future__ import annotations

import threading
from collections.abc import Callable


class Worker:
    """A daemon thread running ``loop(stop_event)`` until :meth:`stop`."""

    def __init__(self, loop: Callable[[threading.Event], None], name: str) -> None:
        self.stopping = threading.Event()
        self._thread = threading.Thread(target=loop, args=(self.stopping,), name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def stop(self, timeout_s: float = 5.0) -> None:
        self.stopping.set()
        if self._thread.ident is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
