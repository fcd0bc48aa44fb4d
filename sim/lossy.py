"""A lossy UDP link for fault tests: a proxy that drops, duplicates, reorders and delays datagrams.

Clients send to the proxy's port; the proxy forwards to ``upstream`` (e.g. the SITL vehicle) from
its own socket and sends the answers back to the last client address it heard from. A vehicle that
sends to a fixed port instead of listening (ArduPilot's ``--serial1 udpclient:127.0.0.1:14570``,
pymavlink's ``udpout``) is reached by binding the proxy's upstream socket there (``back``) and
leaving ``upstream`` None: the proxy then answers the address the vehicle last sent from. Each
direction has its own :class:`Impairment` with its own seeded generator, so the fate of the n-th
datagram in a direction depends only on the seed and n: runs with the same traffic see the same
losses.

Targeted faults come from *rules*, checked before the random impairment: :class:`DropNth` drops the
n-th datagram carrying a given MAVLink message (one lost MISSION_REQUEST), :class:`CutAfter` cuts the
link both ways for a while once a given message has passed n times (a link lost mid-upload).

Run ``python -m sim.lossy --upstream 127.0.0.1:14560 --drop 0.2 --seed 1`` (or ``--back 127.0.0.1:14570``
for a vehicle that sends there); in-process use
``LossyProxy(...).start()`` … ``.stop()``. One thread (owned by the proxy) does all the work.
"""

from __future__ import annotations

import argparse
import heapq
import logging
import random
import select
import socket
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from lavlink.mavlink.dialects.lavlink_v20 import (
    HEADER_LEN_V2,
    MAVLINK_IFLAG_SIGNED,
    MAVLINK_SIGNATURE_BLOCK_LEN,
    PROTOCOL_MARKER_V2,
)
from lavlink.mavlink.worker import Worker

log = logging.getLogger(__name__)

_MAX_DATAGRAM = 65535
UP, DOWN = 0, 1     # client -> upstream, upstream -> client


def message_ids(data: bytes) -> list[int]:
    """The message ids of the MAVLink 2 frames in one datagram (others are skipped)."""
    ids, i = [], 0
    while i + HEADER_LEN_V2 <= len(data):
        if data[i] != PROTOCOL_MARKER_V2:
            break
        length, incompat = data[i + 1], data[i + 2]
        ids.append(data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16)
        i += HEADER_LEN_V2 + length + 2 + (MAVLINK_SIGNATURE_BLOCK_LEN if incompat & MAVLINK_IFLAG_SIGNED else 0)
    return ids


class Rule(Protocol):
    def __call__(self, direction: int, data: bytes, now: float) -> bool:
        """True: drop this datagram."""


@dataclass
class DropNth:
    """Drop the ``n``-th datagram (1-based) in ``direction`` that carries message ``msg_id``."""

    msg_id: int
    n: int
    direction: int = DOWN
    seen: int = 0
    dropped: int = 0

    def __call__(self, direction: int, data: bytes, now: float) -> bool:
        if direction != self.direction or self.msg_id not in message_ids(data):
            return False
        self.seen += 1
        if self.seen == self.n:
            self.dropped += 1
            return True
        return False


@dataclass
class CutAfter:
    """Once message ``msg_id`` has passed ``n`` times in ``direction`` (after :meth:`arm`), drop
    everything both ways for ``seconds``."""

    msg_id: int
    n: int
    seconds: float
    direction: int = UP
    armed: bool = False
    seen: int = 0
    cut_at: float | None = None

    def arm(self) -> None:
        self.armed, self.seen, self.cut_at = True, 0, None

    @property
    def over(self) -> bool:
        return self.cut_at is not None and not self.armed

    def __call__(self, direction: int, data: bytes, now: float) -> bool:
        if self.cut_at is not None:
            if now < self.cut_at + self.seconds:
                return True
            self.armed = False
            return False
        if self.armed and direction == self.direction and self.msg_id in message_ids(data):
            self.seen += 1
            if self.seen >= self.n:
                self.cut_at = now
        return False


@dataclass(frozen=True)
class LossConfig:
    """Probabilities (0..1) and delays (seconds) for one direction."""

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0  # probability that a datagram is held back so later ones overtake it
    delay_s: float = 0.0
    jitter_s: float = 0.0  # uniform extra delay in [0, jitter_s)
    reorder_delay_s: float = 0.02

    def __post_init__(self) -> None:
        for name in ("drop", "duplicate", "reorder"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be a probability")
        if self.delay_s < 0 or self.jitter_s < 0 or self.reorder_delay_s < 0:
            raise ValueError("delays must be >= 0")


@dataclass
class Stats:
    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    sent: int = 0


@dataclass
class Impairment:
    """The seeded decisions for one direction (no sockets: testable on its own)."""

    config: LossConfig
    seed: int | str
    stats: Stats = field(default_factory=Stats)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def fate(self, now: float) -> list[float]:
        """Release times for the copies of one datagram arriving at ``now`` (empty: dropped)."""
        c, rng = self.config, self._rng
        self.stats.received += 1
        # draw every number for every datagram, so one decision never shifts the others
        drop, dup, reorder, jitter, jitter2 = (rng.random() for _ in range(5))
        if drop < c.drop:
            self.stats.dropped += 1
            return []
        first = now + c.delay_s + jitter * c.jitter_s
        if reorder < c.reorder:
            self.stats.reordered += 1
            first += c.reorder_delay_s
        times = [first]
        if dup < c.duplicate:
            self.stats.duplicated += 1
            times.append(first + c.delay_s * 0.5 + jitter2 * c.jitter_s + 1e-4)
        return times


class LossyProxy:
    """UDP proxy on 127.0.0.1 between clients and ``upstream`` (None: whoever sends to ``back``)."""

    def __init__(
        self,
        upstream: tuple[str, int] | None,
        up: LossConfig = LossConfig(),
        down: LossConfig | None = None,
        *,
        seed: int = 0,
        listen: tuple[str, int] = ("127.0.0.1", 0),
        back: tuple[str, int] | None = None,
        rules: Sequence[Rule] = (),
    ) -> None:
        if upstream is None and back is None:
            raise ValueError("a proxy needs an upstream address, or a back address the vehicle sends to")
        self.upstream = upstream
        self.rules = tuple(rules)
        self.up = Impairment(up, f"{seed}-up")  # client -> upstream
        self.down = Impairment(down if down is not None else up, f"{seed}-down")  # upstream -> client
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind(listen)
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._back.bind(back if back is not None else (listen[0], 0))
        except OSError:   # e.g. the vehicle's port is held by another process: close what was opened
            self._front.close()
            self._back.close()
            raise
        for s in (self._front, self._back):
            s.setblocking(False)
            # bursts (a whole mission's worth of datagrams) must wait here, not be dropped by the
            # kernel: losses are this proxy's to decide (the kernel caps the size silently)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self._client: tuple[str, int] | None = None
        self._learn_upstream = upstream is None
        self._queue: list[tuple[float, int, int, bytes]] = []  # (release, order, direction, data)
        self._order = 0
        self._worker = Worker(self._run, "lossy-proxy")

    @property
    def port(self) -> int:
        return int(self._front.getsockname()[1])

    @property
    def url(self) -> str:
        """pymavlink URL for a client of the proxy."""
        return f"udpout:127.0.0.1:{self.port}"

    def start(self) -> LossyProxy:
        self._worker.start()
        return self

    def stop(self) -> None:
        self._worker.stop()
        self._front.close()
        self._back.close()

    def __enter__(self) -> LossyProxy:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _schedule(self, impairment: Impairment, direction: int, data: bytes, now: float) -> None:
        for release in impairment.fate(now):
            self._order += 1
            heapq.heappush(self._queue, (release, self._order, direction, data))

    def _run(self, stopping: threading.Event) -> None:
        while not stopping.is_set():
            now = time.monotonic()
            wait = 0.05 if not self._queue else max(0.0, min(0.05, self._queue[0][0] - now))
            try:
                ready, _, _ = select.select([self._front, self._back], [], [], wait)
            except (OSError, ValueError):
                break
            now = time.monotonic()
            for sock in ready:
                for _ in range(256):  # drain, bounded
                    try:
                        data, addr = sock.recvfrom(_MAX_DATAGRAM)
                    except (BlockingIOError, ConnectionRefusedError):
                        break
                    except OSError:
                        break
                    direction = UP if sock is self._front else DOWN
                    if direction == UP:
                        self._client = addr
                    elif self._learn_upstream:
                        self.upstream = addr
                    if any([rule(direction, data, now) for rule in self.rules]):   # every rule sees every datagram
                        continue
                    self._schedule(self.up if direction == UP else self.down, direction, data, now)
            while self._queue and self._queue[0][0] <= now:
                _, _, direction, data = heapq.heappop(self._queue)
                try:
                    if direction == 0:
                        if self.upstream is not None:   # else: the vehicle has not spoken yet, and it is lost
                            self._back.sendto(data, self.upstream)
                            self.up.stats.sent += 1
                    elif self._client is not None:
                        self._front.sendto(data, self._client)
                        self.down.stats.sent += 1
                except OSError as exc:  # e.g. upstream not listening yet: that datagram is lost
                    log.debug("lossy proxy: send failed: %s", exc)


def _hostport(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host or "127.0.0.1", int(port)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim.lossy", description="seeded lossy UDP proxy")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--upstream", type=_hostport, metavar="HOST:PORT", help="the vehicle listens here")
    where.add_argument("--back", type=_hostport, metavar="HOST:PORT",
                       help="the vehicle sends here (ArduPilot udpclient, pymavlink udpout)")
    p.add_argument("--listen", type=_hostport, default=("127.0.0.1", 0), metavar="HOST:PORT")
    p.add_argument("--drop", type=float, default=0.0)
    p.add_argument("--duplicate", type=float, default=0.0)
    p.add_argument("--reorder", type=float, default=0.0)
    p.add_argument("--delay", type=float, default=0.0, metavar="S")
    p.add_argument("--jitter", type=float, default=0.0, metavar="S")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr)
    cfg = LossConfig(args.drop, args.duplicate, args.reorder, args.delay, args.jitter)
    with LossyProxy(args.upstream, cfg, seed=args.seed, listen=args.listen, back=args.back) as proxy:
        print(f"listening 127.0.0.1:{proxy.port} connect {proxy.url}", flush=True)
        try:
            threading.Event().wait()
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
