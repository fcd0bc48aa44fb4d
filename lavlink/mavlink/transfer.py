"""Sans-IO mission transfer state machines (MAVLink mission protocol), in the manner of h11.

:class:`MissionClient` (the GCS/bridge side: upload, download, clear, set current) and
:class:`MissionServer` (the vehicle side) never touch a socket or a clock. Each call takes the
received message (a pymavlink ``MAVLink_*_message`` object) or nothing, and the current time in
seconds, and returns a :class:`Step`: the messages to send and the events that happened. The caller
also calls ``poll(now)`` when ``deadline`` has passed, which is where timeouts and retries live.

Sources are taken from the message headers (``get_srcSystem``/``get_srcComponent``); the link layer
has already dropped messages addressed to somebody else. Every reply carries ``mission_type``, and
messages of another mission type than the one being transferred are ignored, so MISSION and FENCE
never mix.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from lavlink.mavlink.items import MissionItem, MissionType, check_sequence
from lavlink.mavlink.result import MissionResult

log = logging.getLogger(__name__)

MAV_CMD_DO_SET_MISSION_CURRENT = 224
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5
MAV_MISSION_ACCEPTED = 0
MAV_MISSION_OPERATION_CANCELLED = 15
# How many times the set-current command is sent before falling back to MISSION_SET_CURRENT:
# a vehicle that silently ignores the command should not cost the full retry budget.
_COMMAND_ATTEMPTS = 2


@dataclass(frozen=True)
class TransferConfig:
    """Timeouts and retries (defaults from the MAVLink mission protocol).

    ``timeout_s`` bounds the wait for a first answer (count, ack, request list, clear, command);
    ``item_timeout_s`` the wait for the next request or item inside a transfer; after ``retries``
    resends without progress a transfer gives up with TIMEOUT. Slow radios need larger values.
    """

    timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    retries: int = 5

    def __post_init__(self) -> None:
        if self.timeout_s <= 0 or self.item_timeout_s <= 0 or self.retries < 0:
            raise ValueError(f"bad transfer config {self}")


class Operation(enum.Enum):
    UPLOAD = "upload"
    DOWNLOAD = "download"
    CLEAR = "clear"
    SET_CURRENT = "set_current"


@dataclass(frozen=True)
class Progress:
    """``done`` of ``total`` items confirmed (monotone within one transfer)."""

    operation: Operation
    mission_type: MissionType
    done: int
    total: int

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total else 1.0


@dataclass(frozen=True)
class TransferDone:
    """A client operation finished; ``items`` is the downloaded plan for a successful download."""

    operation: Operation
    mission_type: MissionType
    result: MissionResult
    items: tuple[MissionItem, ...] = ()


@dataclass(frozen=True)
class PlanAccepted:
    """Server: a complete new plan replaced the old one."""

    mission_type: MissionType
    items: tuple[MissionItem, ...]
    peer: tuple[int, int]


@dataclass(frozen=True)
class PlanCleared:
    """Server: the plan of this type was cleared (MISSION_CLEAR_ALL or a count of 0)."""

    mission_type: MissionType
    peer: tuple[int, int]


@dataclass(frozen=True)
class UploadAborted:
    """Server: an upload ended without a new plan; the old one stays in force."""

    mission_type: MissionType
    result: MissionResult
    peer: tuple[int, int]


Event = Progress | TransferDone | PlanAccepted | PlanCleared | UploadAborted


@dataclass(frozen=True)
class Step:
    """What one call produced: messages to send (in order) and events."""

    send: tuple[Any, ...] = ()
    events: tuple[Event, ...] = ()

    def __add__(self, other: Step) -> Step:
        return Step(self.send + other.send, self.events + other.events)


NOTHING = Step()


def _default_mav() -> Any:
    from lavlink.mavlink.dialect import load

    return load()


def _mission_type(msg: Any) -> int:
    return int(getattr(msg, "mission_type", 0))


def _peer(msg: Any) -> tuple[int, int]:
    return int(msg.get_srcSystem()), int(msg.get_srcComponent())


# --- client ----------------------------------------------------------------------------------


class _Phase(enum.Enum):
    IDLE = enum.auto()
    UPLOAD = enum.auto()  # count sent, answering requests until the final ACK
    LIST = enum.auto()  # request list sent, waiting for the count
    ITEMS = enum.auto()  # requesting items
    CLEAR = enum.auto()
    COMMAND = enum.auto()  # MAV_CMD_DO_SET_MISSION_CURRENT sent
    LEGACY_SET = enum.auto()  # MISSION_SET_CURRENT sent, waiting for MISSION_CURRENT


class MissionClient:
    """The transfer client for one target (system, component). One operation at a time."""

    def __init__(self, target_system: int, target_component: int, *, config: TransferConfig | None = None, mav: Any = None) -> None:
        self.target_system = target_system
        self.target_component = target_component
        self.config = config or TransferConfig()
        self._mav = mav if mav is not None else _default_mav()
        self._reset()

    def _reset(self) -> None:
        self._phase = _Phase.IDLE
        self._op: Operation | None = None
        self._type = MissionType.MISSION
        self._items: tuple[MissionItem, ...] = ()
        self._received: list[MissionItem] = []
        self._count = 0
        self._requested = -1  # highest seq the peer asked for (upload)
        self._asked: set[int] = set()  # every seq the peer asked for in this upload
        self._reported = -1  # highest progress reported
        self._last: Any = None  # what a timeout resends
        self._deadline: float | None = None
        self._retries = 0
        self._seq = 0  # set-current target
        self._confirmation = 0

    # -- state --
    @property
    def busy(self) -> bool:
        return self._phase is not _Phase.IDLE

    @property
    def deadline(self) -> float | None:
        """When :meth:`poll` must be called next (None when idle)."""
        return self._deadline

    # -- starting operations --
    def upload(self, items: Sequence[MissionItem], now: float, mission_type: MissionType | None = None) -> Step:
        """Start an upload. Empty or badly numbered lists are refused without sending anything."""
        items = tuple(items)
        mtype = MissionType(mission_type if mission_type is not None else (items[0].mission_type if items else 0))
        if self.busy:
            return self._refuse(Operation.UPLOAD, mtype, MissionResult.BUSY)
        if not items:
            return self._refuse(Operation.UPLOAD, mtype, MissionResult.NO_ITEMS)
        if not check_sequence(items) or any(it.mission_type != mtype for it in items):
            return self._refuse(Operation.UPLOAD, mtype, MissionResult.INVALID_SEQUENCE)
        self._start(Operation.UPLOAD, _Phase.UPLOAD, mtype, now, self.config.timeout_s)
        self._items = items
        self._count = len(items)
        return self._send_last(self._mav.MAVLink_mission_count_message(self.target_system, self.target_component, len(items), int(mtype)))

    def download(self, mission_type: MissionType, now: float) -> Step:
        mtype = MissionType(mission_type)
        if self.busy:
            return self._refuse(Operation.DOWNLOAD, mtype, MissionResult.BUSY)
        self._start(Operation.DOWNLOAD, _Phase.LIST, mtype, now, self.config.timeout_s)
        return self._send_last(self._mav.MAVLink_mission_request_list_message(self.target_system, self.target_component, int(mtype)))

    def clear(self, mission_type: MissionType, now: float) -> Step:
        mtype = MissionType(mission_type)
        if self.busy:
            return self._refuse(Operation.CLEAR, mtype, MissionResult.BUSY)
        self._start(Operation.CLEAR, _Phase.CLEAR, mtype, now, self.config.timeout_s)
        return self._send_last(self._mav.MAVLink_mission_clear_all_message(self.target_system, self.target_component, int(mtype)))

    def set_current(self, seq: int, now: float) -> Step:
        """MAV_CMD_DO_SET_MISSION_CURRENT, falling back to MISSION_SET_CURRENT when refused or unanswered."""
        if self.busy:
            return self._refuse(Operation.SET_CURRENT, MissionType.MISSION, MissionResult.BUSY)
        if seq < 0:
            return self._refuse(Operation.SET_CURRENT, MissionType.MISSION, MissionResult.INVALID_SEQUENCE)
        self._start(Operation.SET_CURRENT, _Phase.COMMAND, MissionType.MISSION, now, self.config.timeout_s)
        self._seq = seq
        return self._send_command()

    def cancel(self, now: float) -> Step:
        """Abandon the operation; an upload or download tells the peer with OPERATION_CANCELLED."""
        if not self.busy:
            return NOTHING
        send: tuple[Any, ...] = ()
        if self._phase in (_Phase.UPLOAD, _Phase.LIST, _Phase.ITEMS):
            send = (self._cancel_ack(),)
        return Step(send) + self._finish(MissionResult.CANCELLED)

    # -- input --
    def receive(self, msg: Any, now: float) -> Step:
        """Feed one received message; anything not part of the current operation is ignored."""
        if not self.busy or msg is None:
            return NOTHING
        src_sys, src_comp = _peer(msg)
        if src_sys != self.target_system or (self.target_component and src_comp != self.target_component):
            return NOTHING
        mtype = msg.get_type()
        handler = _CLIENT_HANDLERS.get((self._phase, mtype))
        if handler is None:
            return NOTHING
        if mtype.startswith("MISSION_") and mtype not in ("MISSION_CURRENT",) and _mission_type(msg) != self._type:
            return NOTHING
        try:
            return handler(self, msg, now)
        except (AttributeError, TypeError, ValueError) as exc:  # a malformed message must not kill us
            log.warning("dropping malformed %s: %s", mtype, exc)
            return NOTHING

    def poll(self, now: float) -> Step:
        """Handle an expired deadline: resend, or give up with TIMEOUT."""
        if not self.busy or self._deadline is None or now < self._deadline:
            return NOTHING
        self._retries += 1
        if self._phase is _Phase.COMMAND and self._retries >= _COMMAND_ATTEMPTS:
            return self._fallback(now)
        if self._retries > self.config.retries:
            log.info("%s of %s timed out after %d retries", self._op.value if self._op else "?", self._type.name, self.config.retries)
            send: tuple[Any, ...] = ()
            if self._phase in (_Phase.UPLOAD, _Phase.ITEMS):
                send = (self._cancel_ack(),)
            return Step(send) + self._finish(MissionResult.TIMEOUT)
        self._deadline = now + self._wait_s()
        if self._phase is _Phase.COMMAND:
            return self._send_command()
        return Step((self._last,)) if self._last is not None else NOTHING

    # -- helpers --
    def _start(self, op: Operation, phase: _Phase, mtype: MissionType, now: float, wait_s: float) -> None:
        self._reset()
        self._op, self._phase, self._type = op, phase, mtype
        self._deadline = now + wait_s

    def _refuse(self, op: Operation, mtype: MissionType, result: MissionResult) -> Step:
        return Step(events=(TransferDone(op, mtype, result),))

    def _finish(self, result: MissionResult, items: tuple[MissionItem, ...] = ()) -> Step:
        assert self._op is not None
        done = TransferDone(self._op, self._type, result, items)
        self._reset()
        return Step(events=(done,))

    def _send_last(self, msg: Any) -> Step:
        self._last = msg
        return Step((msg,))

    def _wait_s(self) -> float:
        inside = (self._phase is _Phase.UPLOAD and self._requested >= 0) or self._phase is _Phase.ITEMS
        return self.config.item_timeout_s if inside else self.config.timeout_s

    def _progress(self, done: int) -> tuple[Event, ...]:
        if done <= self._reported:
            return ()
        self._reported = done
        assert self._op is not None
        return (Progress(self._op, self._type, done, self._count),)

    def _cancel_ack(self) -> Any:
        return self._mav.MAVLink_mission_ack_message(self.target_system, self.target_component, MAV_MISSION_OPERATION_CANCELLED, int(self._type))

    def _send_command(self) -> Step:
        msg = self._mav.MAVLink_command_long_message(
            self.target_system, self.target_component, MAV_CMD_DO_SET_MISSION_CURRENT, self._confirmation, float(self._seq), 0, 0, 0, 0, 0, 0
        )
        # confirmation counts the resends of one command (0 the first time), as the spec asks.
        self._confirmation = min(self._confirmation + 1, 255)
        return Step((msg,))

    def _fallback(self, now: float) -> Step:
        log.debug("DO_SET_MISSION_CURRENT not accepted; falling back to MISSION_SET_CURRENT")
        self._phase = _Phase.LEGACY_SET
        self._retries = 0
        self._deadline = now + self.config.timeout_s
        return self._send_last(self._mav.MAVLink_mission_set_current_message(self.target_system, self.target_component, self._seq))

    # -- handlers: (phase, message type) -> handler --
    def _on_request(self, msg: Any, now: float) -> Step:
        seq = int(msg.seq)
        if not 0 <= seq < self._count:
            log.warning("peer requested item %d of a %d-item upload", seq, self._count)
            return Step((self._cancel_ack(),)) + self._finish(MissionResult.PROTOCOL_ERROR)
        if seq != 0 and 0 not in self._asked:
            # A receiver starts every upload at item 0. A request for a later item first is the
            # receiver still working on an earlier, abandoned upload (its MISSION_COUNT for ours
            # was lost): answering it with our items would splice two plans into one. Unanswered,
            # the receiver times out while our count is resent, and the upload restarts cleanly.
            log.debug("request for item %d before item 0: a stale transfer's, not answered", seq)
            return NOTHING
        self._asked.add(seq)
        if seq > self._requested:
            self._requested = seq
            self._retries = 0  # progress: the retry budget is per item
        self._deadline = now + self.config.item_timeout_s
        item = self._items[seq]
        out = self._send_last(item.to_message(self._mav, self.target_system, self.target_component))
        return Step(out.send, self._progress(seq))

    def _on_upload_ack(self, msg: Any, now: float) -> Step:
        result = MissionResult.from_ack(int(msg.type))
        if result is MissionResult.ACCEPTED:
            if self._requested < 0:
                # No receiver accepts a non-empty plan it never requested: this is the late answer
                # to the previous upload's repeated last item (its ACK had been lost). Not ours.
                log.debug("ignoring an ACCEPTED that precedes every request (stale)")
                return NOTHING
            if len(self._asked) != self._count:
                log.warning("ACK ACCEPTED after %d of %d items: protocol error", len(self._asked), self._count)
                return self._finish(MissionResult.PROTOCOL_ERROR)
            return Step(events=self._progress(self._count)) + self._finish(result)
        return self._finish(result)

    def _on_count(self, msg: Any, now: float) -> Step:
        count = int(msg.count)
        if self._phase is _Phase.ITEMS:
            # our request-list resend crossed the count: ask again for what we expect
            if count == self._count and not self._received:
                return self._request_expected(now)
            return NOTHING
        if count == 0:
            return Step((self._accepted_ack(),)) + self._finish(MissionResult.ACCEPTED, ())
        self._phase, self._count, self._retries = _Phase.ITEMS, count, 0
        return Step(events=self._progress(0)) + self._request_expected(now)

    def _request_expected(self, now: float) -> Step:
        self._deadline = now + self.config.item_timeout_s
        seq = len(self._received)
        return self._send_last(self._mav.MAVLink_mission_request_int_message(self.target_system, self.target_component, seq, int(self._type)))

    def _accepted_ack(self) -> Any:
        return self._mav.MAVLink_mission_ack_message(self.target_system, self.target_component, MAV_MISSION_ACCEPTED, int(self._type))

    def _on_item(self, msg: Any, now: float) -> Step:
        seq = int(msg.seq)
        expected = len(self._received)
        if seq < expected:
            return NOTHING  # a duplicate
        if seq > expected:
            return self._request_expected(now)  # out of order: ask for the one we need
        self._received.append(MissionItem.from_message(msg))
        self._retries = 0
        events = self._progress(len(self._received))
        if len(self._received) == self._count:
            items = tuple(self._received)
            return Step((self._accepted_ack(),), events) + self._finish(MissionResult.ACCEPTED, items)
        return Step(events=events) + self._request_expected(now)

    def _on_nack(self, msg: Any, now: float) -> Step:
        result = MissionResult.from_ack(int(msg.type))
        if result is MissionResult.ACCEPTED and self._phase is not _Phase.CLEAR:
            return self._finish(MissionResult.PROTOCOL_ERROR)  # the downloading side sends the ACK
        return self._finish(result)

    def _on_command_ack(self, msg: Any, now: float) -> Step:
        if int(msg.command) != MAV_CMD_DO_SET_MISSION_CURRENT:
            return NOTHING
        if int(msg.result) == MAV_RESULT_ACCEPTED:
            return self._finish(MissionResult.ACCEPTED)
        if int(msg.result) == MAV_RESULT_IN_PROGRESS:
            self._deadline = now + self.config.timeout_s
            return NOTHING
        return self._fallback(now)

    def _on_mission_current(self, msg: Any, now: float) -> Step:
        if int(msg.seq) == self._seq:
            return self._finish(MissionResult.ACCEPTED)
        return NOTHING


_CLIENT_HANDLERS: dict[tuple[_Phase, str], Callable[[MissionClient, Any, float], Step]] = {
    (_Phase.UPLOAD, "MISSION_REQUEST_INT"): MissionClient._on_request,
    (_Phase.UPLOAD, "MISSION_REQUEST"): MissionClient._on_request,  # legacy: answered with ITEM_INT
    (_Phase.UPLOAD, "MISSION_ACK"): MissionClient._on_upload_ack,
    (_Phase.LIST, "MISSION_COUNT"): MissionClient._on_count,
    (_Phase.LIST, "MISSION_ACK"): MissionClient._on_nack,
    (_Phase.ITEMS, "MISSION_COUNT"): MissionClient._on_count,
    (_Phase.ITEMS, "MISSION_ITEM_INT"): MissionClient._on_item,
    (_Phase.ITEMS, "MISSION_ITEM"): MissionClient._on_item,
    (_Phase.ITEMS, "MISSION_ACK"): MissionClient._on_nack,
    (_Phase.CLEAR, "MISSION_ACK"): MissionClient._on_nack,
    (_Phase.COMMAND, "COMMAND_ACK"): MissionClient._on_command_ack,
    (_Phase.LEGACY_SET, "MISSION_CURRENT"): MissionClient._on_mission_current,
}


# --- server ----------------------------------------------------------------------------------


@dataclass
class _Upload:
    peer: tuple[int, int]
    count: int
    items: list[MissionItem] = field(default_factory=list)
    next_request: float = 0.0  # when to re-request the expected item
    give_up: float = 0.0  # silence after which the upload is abandoned


@dataclass
class _Download:
    peer: tuple[int, int]
    items: tuple[MissionItem, ...]
    give_up: float = 0.0


def accept_any(item: MissionItem) -> MissionResult:
    return MissionResult.ACCEPTED


class MissionServer:
    """The vehicle side: holds one plan per mission type, accepts uploads, serves downloads.

    A new plan replaces the old one only when all its items have arrived (then ``PlanAccepted``);
    until then the old plan is the one served and flown. ``validate`` can refuse an item with a
    MAV_MISSION_RESULT (the upload then ends with that NACK); ``capacity`` bounds the item count
    (NO_SPACE beyond it).
    """

    def __init__(
        self,
        *,
        config: TransferConfig | None = None,
        mav: Any = None,
        capacity: int = 1000,
        types: Sequence[MissionType] = (MissionType.MISSION, MissionType.FENCE),
        validate: Callable[[MissionItem], MissionResult] = accept_any,
    ) -> None:
        self.config = config or TransferConfig()
        self._mav = mav if mav is not None else _default_mav()
        self.capacity = capacity
        self.types = frozenset(MissionType(t) for t in types)
        self.validate = validate
        self._plans: dict[MissionType, tuple[MissionItem, ...]] = {t: () for t in self.types}
        self._uploads: dict[MissionType, _Upload] = {}
        self._downloads: dict[MissionType, _Download] = {}
        # per type: (peer, count, last item) of the last accepted upload, to answer a repeated
        # last item whose ACK was lost
        self._last_accepted: dict[MissionType, tuple[tuple[int, int], int, MissionItem]] = {}

    def plan(self, mission_type: MissionType = MissionType.MISSION) -> tuple[MissionItem, ...]:
        return self._plans.get(MissionType(mission_type), ())

    def set_plan(self, mission_type: MissionType, items: Sequence[MissionItem]) -> None:
        """Replace a plan locally (the vehicle puts home at seq 0 this way)."""
        self._plans[MissionType(mission_type)] = tuple(items)

    def uploading(self, mission_type: MissionType = MissionType.MISSION) -> bool:
        return MissionType(mission_type) in self._uploads

    @property
    def deadline(self) -> float | None:
        times = [u.next_request for u in self._uploads.values()] + [d.give_up for d in self._downloads.values()]
        return min(times) if times else None

    def receive(self, msg: Any, now: float) -> Step:
        """Feed one received message; unknown, stray or malformed ones are logged and dropped."""
        if msg is None:
            return NOTHING
        handler = _SERVER_HANDLERS.get(msg.get_type())
        if handler is None:
            return NOTHING
        try:
            mtype = MissionType(_mission_type(msg))
        except ValueError:
            log.warning("dropping %s with unknown mission_type %s", msg.get_type(), _mission_type(msg))
            return NOTHING
        try:
            if mtype not in self.types:
                return self._ack(_peer(msg), mtype, MissionResult.UNSUPPORTED)
            return handler(self, msg, mtype, now)
        except (AttributeError, TypeError, ValueError) as exc:
            log.warning("dropping malformed %s: %s", msg.get_type(), exc)
            return NOTHING

    def poll(self, now: float) -> Step:
        step = NOTHING
        for mtype, up in list(self._uploads.items()):
            if now >= up.give_up:
                log.info("upload of %s from %s abandoned after silence", mtype.name, up.peer)
                del self._uploads[mtype]
                step += self._ack(up.peer, mtype, MissionResult.OPERATION_CANCELLED)
                step += Step(events=(UploadAborted(mtype, MissionResult.TIMEOUT, up.peer),))
            elif now >= up.next_request:
                up.next_request = now + self.config.item_timeout_s
                step += self._request(up, mtype)
        for mtype, down in list(self._downloads.items()):
            if now >= down.give_up:
                del self._downloads[mtype]  # the client went away; nothing to tell it
        return step

    # -- helpers --
    def _patience_s(self) -> float:
        # Longer than the client's own patience, so that a client sees its own clear TIMEOUT
        # rather than our cancellation.
        return self.config.timeout_s * (self.config.retries + 1)

    def _ack(self, peer: tuple[int, int], mtype: MissionType, result: MissionResult) -> Step:
        return Step((self._mav.MAVLink_mission_ack_message(peer[0], peer[1], int(result), int(mtype)),))

    def _request(self, up: _Upload, mtype: MissionType) -> Step:
        seq = len(up.items)
        return Step((self._mav.MAVLink_mission_request_int_message(up.peer[0], up.peer[1], seq, int(mtype)),))

    def _abort(self, mtype: MissionType, up: _Upload, result: MissionResult) -> Step:
        del self._uploads[mtype]
        return self._ack(up.peer, mtype, result) + Step(events=(UploadAborted(mtype, result, up.peer),))

    # -- handlers --
    def _on_count(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer, count = _peer(msg), int(msg.count)
        self._uploads.pop(mtype, None)  # a new count restarts any upload in progress
        if count == 0:
            self._plans[mtype] = ()
            self._last_accepted.pop(mtype, None)
            return self._ack(peer, mtype, MissionResult.ACCEPTED) + Step(events=(PlanCleared(mtype, peer),))
        if count > self.capacity:
            return self._ack(peer, mtype, MissionResult.NO_SPACE)
        up = _Upload(peer, count, next_request=now + self.config.item_timeout_s, give_up=now + self._patience_s())
        self._uploads[mtype] = up
        return self._request(up, mtype)

    def _on_item(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer, seq = _peer(msg), int(msg.seq)
        up = self._uploads.get(mtype)
        if up is None or up.peer != peer:
            last = self._last_accepted.get(mtype)
            if up is None and last is not None and last[0] == peer and seq == last[1] - 1:
                # the client missed our final ACK and resent its last item
                return self._ack(peer, mtype, MissionResult.ACCEPTED)
            log.debug("stray MISSION_ITEM %d of %s from %s", seq, mtype.name, peer)
            return NOTHING
        expected = len(up.items)
        if seq < expected:
            return NOTHING  # duplicate: already stored
        if seq > expected:
            up.next_request = now + self.config.item_timeout_s
            return self._request(up, mtype)  # out of order: dropped, ask for the expected one
        item = MissionItem.from_message(msg)
        verdict = self.validate(item)
        if verdict is not MissionResult.ACCEPTED:
            log.info("item %d of %s refused: %s", seq, mtype.name, verdict.name)
            return self._abort(mtype, up, verdict)
        up.items.append(item)
        up.next_request = now + self.config.item_timeout_s
        up.give_up = now + self._patience_s()
        if len(up.items) < up.count:
            return self._request(up, mtype)
        del self._uploads[mtype]
        plan = tuple(up.items)
        self._plans[mtype] = plan
        self._last_accepted[mtype] = (peer, up.count, plan[-1])
        return self._ack(peer, mtype, MissionResult.ACCEPTED) + Step(events=(PlanAccepted(mtype, plan, peer),))

    def _on_request_list(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer = _peer(msg)
        plan = self._plans[mtype]
        if plan:
            self._downloads[mtype] = _Download(peer, plan, give_up=now + self._patience_s())
        return Step((self._mav.MAVLink_mission_count_message(peer[0], peer[1], len(plan), int(mtype)),))

    def _on_request(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer, seq = _peer(msg), int(msg.seq)
        down = self._downloads.get(mtype)
        if down is None or down.peer != peer:
            log.debug("stray MISSION_REQUEST %d of %s from %s", seq, mtype.name, peer)
            return NOTHING
        if not 0 <= seq < len(down.items):
            del self._downloads[mtype]
            return self._ack(peer, mtype, MissionResult.INVALID_SEQUENCE)
        down.give_up = now + self._patience_s()
        return Step((down.items[seq].to_message(self._mav, peer[0], peer[1]),))

    def _on_ack(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer = _peer(msg)
        down = self._downloads.get(mtype)
        if down is not None and down.peer == peer:
            del self._downloads[mtype]
            return NOTHING
        up = self._uploads.get(mtype)
        if up is not None and up.peer == peer and int(msg.type) == MAV_MISSION_OPERATION_CANCELLED:
            del self._uploads[mtype]
            return Step(events=(UploadAborted(mtype, MissionResult.OPERATION_CANCELLED, peer),))
        return NOTHING

    def _on_clear(self, msg: Any, mtype: MissionType, now: float) -> Step:
        peer = _peer(msg)
        self._uploads.pop(mtype, None)
        self._downloads.pop(mtype, None)
        self._plans[mtype] = ()
        self._last_accepted.pop(mtype, None)
        return self._ack(peer, mtype, MissionResult.ACCEPTED) + Step(events=(PlanCleared(mtype, peer),))


_SERVER_HANDLERS: dict[str, Callable[[MissionServer, Any, MissionType, float], Step]] = {
    "MISSION_COUNT": MissionServer._on_count,
    "MISSION_ITEM_INT": MissionServer._on_item,
    "MISSION_ITEM": MissionServer._on_item,
    "MISSION_REQUEST_LIST": MissionServer._on_request_list,
    "MISSION_REQUEST_INT": MissionServer._on_request,
    "MISSION_REQUEST": MissionServer._on_request,  # legacy: answered with MISSION_ITEM_INT
    "MISSION_ACK": MissionServer._on_ack,
    "MISSION_CLEAR_ALL": MissionServer._on_clear,
}
