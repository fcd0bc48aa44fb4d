"""The link layer: the one place that owns a MAVLink socket and the thread that reads it.

:class:`MavLink` opens its transport itself (:mod:`lavlink.mavlink.transport`: UDP in/out, TCP
client/server, serial; a bad URL, a port in use, a refused connection or a missing device is one
:class:`LinkError` line) and parses with its own ``MAVLink`` object of the lavlink dialect, so
every frame is MAVLink 2 and pymavlink's process-wide state (its global dialect, ``MAVLINK20``) is
never touched. Explicit system and component ids, one reader thread (exactly one reader per
connection), one lock around sending and parsing (sequence numbers and the signing state are not
thread-safe), messages addressed to another system/component dropped, optional heartbeat, optional
tlog of both directions, optional MAVLink 2 signing (:mod:`lavlink.mavlink.signing`: signed outgoing
frames; unsigned, wrongly signed, replayed and far-future frames rejected and counted; the
timestamps persisted before a frame is acted on). A ``udpin`` link answers a sender only after one
of its frames passed the signature check, plus the configured ``answer`` addresses. Consumers take
a :class:`Subscription` (a queue fed by the reader thread, optionally filtered there) and do their
work on their own thread, so the reader never blocks.

Operations on one vehicle over a link (:func:`~lavlink.mavlink.operations.drive`,
:class:`~lavlink.mavlink.operations.MissionLink`) live in :mod:`lavlink.mavlink.operations`.
"""

from __future__ import annotations

import logging
import queue
import select
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lavlink.mavlink.dialect import load
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_AUTOPILOT_INVALID,
    MAV_COMP_ID_MISSIONPLANNER,
    MAV_STATE_ACTIVE,
    MAV_TYPE_GCS,
)
from lavlink.mavlink.tlog import TlogWriter
from lavlink.mavlink.transport import (LinkAddress, LinkError, Transport, UdpIn, normalise_url, open_transport,
                                       parse_host_port, parse_url)
from lavlink.mavlink.worker import Worker
from lavlink.mavlink.signing import LinkSigning, SigningConfig, SigningState, SigningStateError, SigningStats

log = logging.getLogger(__name__)

_READ_WAIT_S = 0.05  # reader select() timeout: bounds how long close() waits for the thread
MAX_PEERS = 16  # udpin: addresses a link answers at most (pymavlink would keep every sender forever)
_REOPEN_S = 1.0  # an ended TCP or serial stream is reopened this often

__all__ = ["Heartbeat", "LinkAddress", "LinkError", "MavLink", "Subscription", "normalise_url", "parse_url"]


@dataclass(frozen=True)
class Heartbeat:
    """What the link's own 1 Hz heartbeat says (default: a ground station)."""

    type: int = MAV_TYPE_GCS
    autopilot: int = MAV_AUTOPILOT_INVALID
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = MAV_STATE_ACTIVE
    interval_s: float = 1.0


class Subscription:
    """Messages the link received since :meth:`MavLink.subscribe`, in order.

    With ``into``, they go into that queue instead (several links can feed one consumer), as
    ``(tag, msg)`` pairs when a ``tag`` is given. A full queue drops (and counts) the message
    rather than block the reader thread. ``accept`` runs on the reader thread before the message is
    queued (a rate limit there keeps a flood out of the queue); what it refuses is not queued.
    """

    def __init__(self, link: MavLink, maxsize: int, into: queue.Queue[Any] | None = None, tag: str | None = None,
                 accept: Callable[[Any], bool] | None = None) -> None:
        self._link = link
        self._queue: queue.Queue[Any] = into if into is not None else queue.Queue(maxsize)
        self._tag = tag
        self._accept = accept
        self.dropped = 0
        self.filtered = 0

    def _put(self, msg: Any) -> None:
        if self._accept is not None and not self._accept(msg):
            self.filtered += 1
            return
        try:
            self._queue.put_nowait(msg if self._tag is None else (self._tag, msg))
        except queue.Full:
            self.dropped += 1

    def get(self, timeout_s: float | None) -> Any | None:
        """The next message, or None after ``timeout_s`` (0: don't wait)."""
        try:
            if timeout_s is not None and timeout_s <= 0:
                return self._queue.get_nowait()
            return self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def wait(self, predicate: Callable[[Any], bool], timeout_s: float) -> Any | None:
        """The first message (from now on) for which ``predicate`` holds, or None after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            msg = self.get(left)
            if msg is not None and predicate(msg):
                return msg
        return None

    def drain(self) -> list[Any]:
        """Everything queued now, without waiting."""
        out = []
        for _ in range(self._queue.maxsize or 1_000_000):
            msg = self.get(0)
            if msg is None:
                break
            out.append(msg)
        return out

    def close(self) -> None:
        self._link._unsubscribe(self)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class MavLink:
    """One MAVLink connection with its reader thread. Use as a context manager or start()/close().

    The URL is checked when the link is made (:class:`LinkError` for a bad one) and the transport
    opened by :meth:`start` (:class:`LinkError`, one line, when it cannot be: a port in use, a
    refused connection, a missing device; see :mod:`lavlink.mavlink.transport`). ``answer``
    (``HOST:PORT`` strings) are peers a ``udpin`` link sends to from the start, whatever it hears;
    any other sender is answered only after one of its frames passed the signature check (on an
    unsigned link: parsed), at most ``max_peers`` of them.
    """

    def __init__(
        self,
        url: str,
        *,
        source_system: int = 255,
        source_component: int = MAV_COMP_ID_MISSIONPLANNER,
        heartbeat: Heartbeat | None = Heartbeat(),
        tlog: Path | str | TlogWriter | None = None,
        tlog_received: bool = True,
        name: str = "mavlink",
        signing: SigningConfig | None = None,
        max_peers: int = MAX_PEERS,
        answer: Sequence[str] = (),
        connect_timeout_s: float = 5.0,
    ) -> None:
        if not (1 <= source_system <= 255 and 1 <= source_component <= 255):
            raise ValueError("source_system and source_component must be 1..255 (0 means broadcast)")
        self.address = parse_url(url)
        self.url = str(self.address)
        self._given_url = url
        self._answer = tuple(parse_host_port(a, what="an answered peer address") for a in answer)
        if self._answer and self.address.scheme != "udpin":
            raise LinkError(f"{url}: answered peer addresses only apply to udpin links")
        self.connect_timeout_s = connect_timeout_s
        self.source_system = source_system
        self.source_component = source_component
        self.heartbeat = heartbeat
        self.name = name
        self.mav = load()  # the dialect module: message classes and enums
        # A TlogWriter passed in is shared (its owner closes it); a path makes the link its owner.
        self._tlog_path = Path(tlog) if isinstance(tlog, (str, Path)) and tlog else None
        self._tlog: TlogWriter | None = tlog if isinstance(tlog, TlogWriter) else None
        self._tlog_owned = self._tlog_path is not None
        self._tlog_received = tlog_received
        self._conn: Transport | None = None
        self._send_lock = threading.Lock()
        self._subs_lock = threading.Lock()
        self._subs: list[Subscription] = []
        self._worker = Worker(self._run, f"{name}-reader")
        self._peers = threading.Condition()
        self._heartbeats: dict[tuple[int, int], Any] = {}
        self._signing = LinkSigning(signing, name) if signing is not None else None
        self.max_peers = max_peers
        self.received = 0
        self.bad = 0
        self.stream_ended = 0     # times a TCP or serial stream ended (and was reopened, or not yet)
        self.unknown_dropped = 0  # frames of unknown message ids dropped on a signed link (unauthenticated)

    @property
    def signed(self) -> bool:
        return self._signing is not None

    def signing_stats(self) -> SigningStats | None:
        """Signature check counters (None on an unsigned link)."""
        return self._signing.stats() if self._signing is not None else None

    def signing_state(self) -> SigningState | None:
        """Our signing clock and each peer stream's last timestamp (None on an unsigned link)."""
        if self._signing is None or self._conn is None:
            return None
        with self._send_lock:
            return self._signing.state()

    def save_signing_state(self) -> None:
        """Persist the signing timestamps now (the link also does it before acting on a frame that
        passes its stream's reservation, and at close)."""
        if self._signing is None or self._conn is None:
            return
        with self._send_lock:
            self._signing._write(self._signing.state())

    @property
    def answered(self) -> frozenset[tuple[str, int]]:
        """The addresses a ``udpin`` link sends to now (others: the one peer)."""
        conn = self._conn
        return frozenset(conn.clients) if isinstance(conn, UdpIn) else frozenset()

    # -- lifetime --
    def start(self) -> MavLink:
        """Open the transport and start the reader; :class:`LinkError` when it cannot be opened."""
        conn = open_transport(self.address, self._given_url, max_peers=self.max_peers, answer=self._answer,
                              connect_timeout_s=self.connect_timeout_s)
        try:
            # our own parser of the lavlink dialect: pymavlink's global dialect and MAVLINK20 are
            # left alone, and every frame we send is MAVLink 2 (mission_type survives)
            mav = self.mav.MAVLink(conn, srcSystem=self.source_system, srcComponent=self.source_component)
            mav.robust_parsing = True
            conn.mav = mav
            if self._signing is not None:
                try:
                    self._signing.attach(mav)
                except SigningStateError as exc:
                    raise LinkError(f"{self._given_url}: {exc}") from None
            if self._tlog_path is not None:
                self._tlog = TlogWriter(self._tlog_path)
        except BaseException:
            conn.close()
            if self._signing is not None:
                self._signing.close(save=False)     # release the state file for the next try
            raise
        self._conn = conn
        self._worker.start()
        return self

    def close(self) -> None:
        self._worker.stop()
        if self._signing is not None and self._conn is not None:
            with self._send_lock:
                self._signing.close()
        if self._conn is not None:
            self._conn.close()
        if self._tlog is not None and self._tlog_owned:
            self._tlog.close()

    def __enter__(self) -> MavLink:
        return self.start() if self._conn is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def local_address(self) -> tuple[str, int]:
        """The bound (host, port) of a socket link (for ``udpin:…:0``: the port the OS chose)."""
        assert self._conn is not None, "the link is not started"
        return self._conn.local_address()

    # -- sending --
    def send(self, msg: Any) -> None:
        """Pack with our ids and send; recorded in the tlog. Socket errors are logged, not raised."""
        conn = self._conn
        assert conn is not None, "the link is not started"
        with self._send_lock:
            if self._signing is not None:
                self._signing.before_send()
            try:
                conn.mav.send(msg)
            except OSError as exc:
                log.debug("%s: send %s failed: %s", self.name, msg.get_type(), exc)
                return
            if self._tlog is not None:
                self._tlog.write_message(msg)

    def send_all(self, msgs: Sequence[Any]) -> None:
        for msg in msgs:
            self.send(msg)

    # -- receiving --
    def subscribe(self, maxsize: int = 10_000, *, into: queue.Queue[Any] | None = None, tag: str | None = None,
                  accept: Callable[[Any], bool] | None = None) -> Subscription:
        """Every accepted message from now on, until the subscription is closed (see :class:`Subscription`)."""
        sub = Subscription(self, maxsize, into, tag, accept)
        with self._subs_lock:
            self._subs.append(sub)
        return sub

    def _unsubscribe(self, sub: Subscription) -> None:
        with self._subs_lock:
            if sub in self._subs:
                self._subs.remove(sub)

    def heartbeat_of(self, system: int, component: int) -> Any | None:
        """The last HEARTBEAT received from (system, component), or None."""
        with self._peers:
            return self._heartbeats.get((system, component))

    def wait_heartbeat(self, timeout_s: float, *, system: int | None = None, autopilot: bool = True) -> tuple[int, int] | None:
        """(system, component) of a peer that sent a heartbeat (an autopilot unless told otherwise)."""

        def found() -> tuple[int, int] | None:
            for (sysid, compid), hb in self._heartbeats.items():
                if system is not None and sysid != system:
                    continue
                if autopilot and hb.autopilot == MAV_AUTOPILOT_INVALID:
                    continue
                return sysid, compid
            return None

        deadline = time.monotonic() + timeout_s
        with self._peers:
            while (peer := found()) is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._peers.wait(left)
            return peer

    def _accept(self, msg: Any) -> bool:
        # drop what is addressed to someone else (0 = broadcast)
        target_system = getattr(msg, "target_system", 0)
        if target_system not in (0, self.source_system):
            return False
        target_component = getattr(msg, "target_component", 0)
        return target_component in (0, self.source_component)

    def _run(self, stopping: threading.Event) -> None:
        conn = self._conn
        assert conn is not None
        next_heartbeat = time.monotonic()
        next_reopen = 0.0
        ended = False
        while not stopping.is_set():
            now = time.monotonic()
            if self.heartbeat is not None and now >= next_heartbeat:
                hb = self.heartbeat
                self.send(self.mav.MAVLink_heartbeat_message(hb.type, hb.autopilot, hb.base_mode, hb.custom_mode, hb.system_status, 3))
                next_heartbeat = now + hb.interval_s
            if ended:
                # a TCP peer or serial device went away: try again every second, quietly
                if now >= next_reopen:
                    next_reopen = now + _REOPEN_S
                    if conn.reopen():
                        log.warning("%s: %s is back", self.name, self._given_url)
                        self._reset_parser(conn)
                        ended = False
                stopping.wait(_READ_WAIT_S)
                continue
            try:
                ready, _, _ = select.select([conn.fileno()], [], [], _READ_WAIT_S)
            except (OSError, ValueError):
                if stopping.is_set():
                    break
                raise
            if not ready:
                continue
            # drain what is there, bounded so heartbeats and stop requests are not starved
            for _ in range(1000):
                got = conn.read()
                if got is None:
                    self.stream_ended += 1
                    log.warning("%s: %s ended (peer closed or device gone); reopening every %.0f s",
                                self.name, self._given_url, _REOPEN_S)
                    ended = True
                    break
                data, sender = got
                if not data:
                    break
                self.receive(data, sender)

    def receive(self, data: bytes, sender: Any = None) -> list[Any]:
        """What the reader thread does with bytes that arrived (one datagram, or a piece of a
        stream) from ``sender``: parse and check them, answer the sender if a frame vouches for it,
        and hand every good frame addressed to us to the subscribers. Returns those frames.

        Public so that a harness can drive the real path without a socket (``lavlink bench fuzz``)."""
        conn = self._conn
        assert conn is not None, "the link is not started"
        try:
            msgs = self._parse(conn, data, sender)
        except Exception as exc:  # pymavlink raises assorted errors on garbage
            log.debug("%s: unparseable input dropped: %s", self.name, exc)
            self.bad += 1
            return []
        return [msg for msg in msgs if self._dispatch(msg)]

    def _parse(self, conn: Transport, data: bytes, sender: Any) -> list[Any]:
        """The frames in ``data``; on udpin, the sender is answered from now on if one of them counts."""
        # Parsing under the send lock: the signature check and the signer share the signing state.
        with self._send_lock:
            mav = conn.mav
            try:
                msgs = mav.parse_buffer(data) or []
            finally:
                # A datagram carries whole frames: bytes left over are a broken frame, not the start
                # of the next datagram's. Dropping them keeps garbage from swallowing the next frame.
                if conn.datagram and mav.buf_len():
                    self._reset_parser(conn)
            if conn.answers_peers and any(self._vouches(m) for m in msgs):
                conn.admit(sender)  # type: ignore[attr-defined]
        return msgs

    def _vouches(self, msg: Any) -> bool:
        """Whether ``msg`` earns its sender an answer: a frame that passed the signature check (on a
        signed link that accepts every unsigned frame, or on an unsigned link: any parsed frame)."""
        if msg.get_type() == "BAD_DATA":
            return False
        if self._signing is None or self._signing.config.allow_all_unsigned:
            return True
        return bool(msg.get_signed())

    def _reset_parser(self, conn: Transport) -> None:
        mav = conn.mav
        mav.buf, mav.buf_index = bytearray(), 0
        mav.expected_length = self.mav.HEADER_LEN_V1 + 2

    def _dispatch(self, msg: Any) -> bool:
        """Hand ``msg`` to the subscribers; False when it is bad or addressed to someone else."""
        if msg.get_type() == "BAD_DATA":
            self.bad += 1
            log.debug("%s: bad data: %s", self.name, getattr(msg, "reason", ""))
            return False
        if self._signing is not None and isinstance(msg, self.mav.MAVLink_unknown):
            # pymavlink returns frames of unknown message ids before it checks their CRC or signature:
            # on a signed link they are unauthenticated, and would spend a spoofed source's rate
            # limit and inbox room. lavlink acts on none of them.
            self.bad += 1
            self.unknown_dropped += 1
            return False
        self.received += 1
        if self._tlog is not None and self._tlog_received:
            self._tlog.write_message(msg)
        if not self._accept(msg):
            return False
        if msg.get_type() == "HEARTBEAT":
            with self._peers:
                self._heartbeats[(msg.get_srcSystem(), msg.get_srcComponent())] = msg
                self._peers.notify_all()
        with self._subs_lock:
            subs = list(self._subs)
        for sub in subs:
            sub._put(msg)
        return True
