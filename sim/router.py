"""Several vehicles behind one UDP port, as MAVProxy with several masters or mavlink-router puts them.

A ground-side program (the bridge) talks to one port; each datagram it sends goes to every vehicle
(they ignore what is addressed to another system, as autopilots do), and every datagram a vehicle
sends comes back to the ground side unchanged. Frames are not parsed: routing whole datagrams keeps
each vehicle's frames, signatures and sequence numbers as they were sent.

``VehicleRouter([(host, port), ...]).start()`` … ``.stop()``; the ground side connects with
``router.url`` (``udpout:127.0.0.1:PORT``).
"""

from __future__ import annotations

import logging
import select
import socket
import threading
from collections.abc import Sequence

from lavlink.mavlink.worker import Worker

log = logging.getLogger(__name__)

_WAIT_S = 0.05
_MAX_DATAGRAM = 65_535


class VehicleRouter:
    """One ground port, one socket per vehicle; a thread of its own forwards between them."""

    def __init__(self, vehicles: Sequence[tuple[str, int]], host: str = "127.0.0.1") -> None:
        self.vehicles = list(vehicles)
        self._ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._ground.bind((host, 0))
        self._legs = []
        for address in self.vehicles:
            leg = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            leg.bind((host, 0))
            leg.connect(address)
            self._legs.append(leg)
        self._peer: tuple[str, int] | None = None     # the ground side, once it has sent
        self.forwarded = 0
        self._worker = Worker(self._run, "vehicle-router")

    @property
    def url(self) -> str:
        host, port = self._ground.getsockname()
        return f"udpout:{host}:{port}"

    def start(self) -> VehicleRouter:
        self._worker.start()
        return self

    def stop(self) -> None:
        self._worker.stop()
        for s in (self._ground, *self._legs):
            s.close()

    def __enter__(self) -> VehicleRouter:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self, stopping: threading.Event) -> None:
        sockets = [self._ground, *self._legs]
        while not stopping.is_set():
            try:
                ready, _, _ = select.select(sockets, [], [], _WAIT_S)
            except (OSError, ValueError):
                return
            for s in ready:
                try:
                    data, sender = s.recvfrom(_MAX_DATAGRAM)
                except OSError:          # a vehicle gone (ECONNREFUSED on a connected socket)
                    continue
                if s is self._ground:
                    self._peer = sender
                    for leg in self._legs:
                        self._send(leg, data)
                elif self._peer is not None:
                    self._send(self._ground, data, self._peer)

    def _send(self, s: socket.socket, data: bytes, to: tuple[str, int] | None = None) -> None:
        try:
            if to is None:
                s.send(data)
            else:
                s.sendto(data, to)
            self.forwarded += 1
        except OSError as exc:
            log.debug("router: send failed: %s", exc)
