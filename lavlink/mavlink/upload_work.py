"""The upload operation of the transfer client: MISSION_COUNT, each requested item, the vehicle's ACK.

See :mod:`lavlink.mavlink.client` for what its table encodes beyond the protocol's happy path (the
vehicle drives the upload, INVALID_SEQUENCE is not final, no splices, a lost final ACK).
"""

from __future__ import annotations

import enum
import logging
from typing import Any

from lavlink.mavlink.items import MissionItem, MissionType
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import NOTHING, Operation, Step, TransferProgress
from lavlink.mavlink.work import BUSY_RECOUNTS, STALL_SILENCES, Work, _Target

log = logging.getLogger(__name__)


class UploadWork(Work):
    """MISSION_COUNT, then each requested item, until the vehicle's MISSION_ACK."""

    operation = Operation.UPLOAD

    class State(enum.Enum):
        COUNT_SENT = "count sent: waiting for the request of item 0"
        ITEMS = "answering requests until the final ACK"
        DONE = "done"

    class Event(enum.Enum):
        REQUEST_FIRST = "request for item 0"
        REQUEST = "request for an item, item 0 having been asked for"
        REQUEST_STALE = "request for a later item before item 0 (an older transfer's)"
        REQUEST_BAD = "request for an item beyond the count"
        ACK_ACCEPTED = "ACCEPTED with every item asked for"
        ACK_STALE = "ACCEPTED before any request (an older upload's)"
        ACK_EARLY = "ACCEPTED before every item was asked for"
        ACK_INVALID_SEQUENCE = "INVALID_SEQUENCE (ArduPilot: the transfer stays open)"
        ACK_CANCELLED = "OPERATION_CANCELLED"
        ACK_IDLE = "ERROR to the last item sent again (ArduPilot: not receiving)"
        ACK_BUSY = "ERROR to the count, BUSY_RECOUNTS times at most (PX4: a transfer of ours still open there)"
        ACK_REFUSED = "any other NACK"
        TIMEOUT = "silence, retries left"
        STALLED = "STALL_SILENCES silences in a row before the last item"
        TIMEOUT_AFTER_LAST = "silence after the last item went out"
        TIMEOUT_AFTER_REPEAT = "silence after the last item went out again"
        GIVE_UP = "silence, no retries left"
        CANCEL = "cancelled by the caller"

    S, E = State, Event
    TRANSITIONS = {
        (S.COUNT_SENT, E.REQUEST_FIRST): (S.ITEMS, "send_item"),
        (S.COUNT_SENT, E.REQUEST_STALE): (S.COUNT_SENT, "ignore"),
        (S.COUNT_SENT, E.ACK_STALE): (S.COUNT_SENT, "ignore"),
        (S.COUNT_SENT, E.ACK_INVALID_SEQUENCE): (S.COUNT_SENT, "ignore"),   # for an older transfer
        (S.COUNT_SENT, E.ACK_CANCELLED): (S.COUNT_SENT, "ignore"),          # the vehicle ending an older one
        (S.COUNT_SENT, E.ACK_REFUSED): (S.DONE, "refused"),                 # NO_SPACE, DENIED, ...
        (S.COUNT_SENT, E.ACK_BUSY): (S.COUNT_SENT, "end_ours_and_recount"),
        (S.COUNT_SENT, E.TIMEOUT): (S.COUNT_SENT, "resend"),
        (S.COUNT_SENT, E.GIVE_UP): (S.DONE, "give_up"),
        (S.COUNT_SENT, E.CANCEL): (S.DONE, "cancel"),
        (S.ITEMS, E.REQUEST_FIRST): (S.ITEMS, "send_item"),
        (S.ITEMS, E.REQUEST): (S.ITEMS, "send_item"),
        (S.ITEMS, E.REQUEST_BAD): (S.DONE, "protocol_error"),
        (S.ITEMS, E.ACK_ACCEPTED): (S.DONE, "accepted"),
        (S.ITEMS, E.ACK_EARLY): (S.DONE, "protocol_error"),
        (S.ITEMS, E.ACK_INVALID_SEQUENCE): (S.ITEMS, "ignore"),
        (S.ITEMS, E.ACK_CANCELLED): (S.DONE, "refused"),
        (S.ITEMS, E.ACK_IDLE): (S.COUNT_SENT, "restart"),
        (S.ITEMS, E.ACK_REFUSED): (S.DONE, "refused"),
        (S.ITEMS, E.TIMEOUT): (S.ITEMS, "wait"),
        (S.ITEMS, E.STALLED): (S.COUNT_SENT, "restart"),
        (S.ITEMS, E.TIMEOUT_AFTER_LAST): (S.ITEMS, "repeat_last"),
        (S.ITEMS, E.TIMEOUT_AFTER_REPEAT): (S.COUNT_SENT, "restart"),
        (S.ITEMS, E.GIVE_UP): (S.DONE, "give_up"),
        (S.ITEMS, E.CANCEL): (S.DONE, "cancel"),
    }
    del S, E

    def __init__(self, target: _Target, items: tuple[MissionItem, ...], mission_type: MissionType) -> None:
        super().__init__(target, mission_type)
        self.upload = items
        self._asked: set[int] = set()
        self._highest = -1       # highest seq asked for: progress, and the retry budget per item
        self._last_sent = -1     # seq of the last item we sent
        self._repeated = False   # the last item was sent again unasked (its ACK may have been lost)
        self._recounts = 0       # counts sent again after a busy vehicle's ERROR
        self._silences = 0       # deadlines passed in a row without a request

    def start(self, now: float) -> Step:
        self.state = self.State.COUNT_SENT
        return self._send_count(now)

    def _send_count(self, now: float) -> Step:
        t = self.t
        return self._send_last(t.mav.MAVLink_mission_count_message(t.system, t.component, len(self.upload),
                                                                   int(self.mission_type)), now)

    def classify(self, msg: Any) -> Event | None:
        E = self.Event
        kind = msg.get_type()
        if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):   # legacy requests get ITEM_INT too
            seq = int(msg.seq)
            if 0 not in self._asked and seq != 0:
                return E.REQUEST_STALE
            if not 0 <= seq < len(self.upload):
                return E.REQUEST_BAD
            return E.REQUEST_FIRST if seq == 0 else E.REQUEST
        if kind == "MISSION_ACK":
            result = MissionResult.from_ack(int(msg.type))
            if result is MissionResult.ACCEPTED:
                if not self._asked:
                    return E.ACK_STALE
                return E.ACK_ACCEPTED if len(self._asked) == len(self.upload) else E.ACK_EARLY
            if result is MissionResult.INVALID_SEQUENCE:
                return E.ACK_INVALID_SEQUENCE
            if result is MissionResult.ERROR and self._repeated:
                return E.ACK_IDLE
            if result is MissionResult.ERROR and self.state is self.State.COUNT_SENT and self._recounts < BUSY_RECOUNTS:
                return E.ACK_BUSY
            return E.ACK_CANCELLED if result is MissionResult.OPERATION_CANCELLED else E.ACK_REFUSED
        return None

    def expire(self, now: float) -> Event:
        event = super().expire(now)
        if event is self.Event.TIMEOUT and self.state is self.State.ITEMS:
            if self._last_sent == len(self.upload) - 1:
                return self.Event.TIMEOUT_AFTER_REPEAT if self._repeated else self.Event.TIMEOUT_AFTER_LAST
            self._silences += 1
            if self._silences >= STALL_SILENCES:
                return self.Event.STALLED
        return event

    def progress(self) -> TransferProgress:
        return TransferProgress(self.operation, self.mission_type, max(self._highest, 0), len(self.upload))

    # -- actions --
    def _send_item(self, msg: Any, now: float) -> Step:
        seq = int(msg.seq)
        self._repeated, self._silences = False, 0
        self._asked.add(seq)
        events: tuple[TransferProgress, ...] = ()
        if seq > self._highest:
            self._highest = seq
            self.retries = 0
            events = (self.progress(),)
        self._last_sent = seq
        t = self.t
        out = self._send_last(self.upload[seq].to_message(t.mav, t.system, t.component), now)
        return Step(out.send, events)

    def _wait(self, msg: Any, now: float) -> Step:
        self.deadline = now + self._wait_s()
        return NOTHING

    def _repeat_last(self, msg: Any, now: float) -> Step:
        self._repeated = True
        return self._resend(msg, now)

    def _restart(self, msg: Any, now: float) -> Step:
        log.debug("upload: no final ACK for the last item; sending MISSION_COUNT again")
        self._asked.clear()
        self._highest, self._last_sent, self._repeated, self._silences = -1, -1, False, 0
        return self._send_count(now)

    def _end_ours_and_recount(self, msg: Any, now: float) -> Step:
        """PX4 answers a count with ERROR while it still sends a download to us ("IGN MISSION_COUNT:
        Busy"), which it does for 5 s after the download's final ACK was lost. Any MISSION_ACK of
        ours ends that (``MavlinkMissionManager::handle_mission_ack``), and OPERATION_CANCELLED also
        ends an upload of ours it still receives ("busy, already receiving"); then the count again.
        On a lossy link the cancel may be lost too: up to :data:`BUSY_RECOUNTS` times."""
        log.debug("upload: ERROR to the count; ending any transfer of ours the vehicle holds open, counting again")
        self._recounts += 1
        return Step((self._ack(MissionResult.OPERATION_CANCELLED),)) + self._send_count(now)

    def _accepted(self, msg: Any, now: float) -> Step:
        self.result = MissionResult.ACCEPTED
        return Step(events=(TransferProgress(self.operation, self.mission_type, len(self.upload), len(self.upload)),))

    def _protocol_error(self, msg: Any, now: float) -> Step:
        log.warning("upload: %s after %d of %d items: protocol error", msg.get_type(), len(self._asked),
                    len(self.upload))
        self.result = MissionResult.PROTOCOL_ERROR
        return Step((self._ack(MissionResult.OPERATION_CANCELLED),))

    def _give_up(self, msg: Any, now: float) -> Step:
        super()._give_up(msg, now)
        return Step((self._ack(MissionResult.OPERATION_CANCELLED),))

    def _cancel(self, msg: Any, now: float) -> Step:
        super()._cancel(msg, now)
        return Step((self._ack(MissionResult.OPERATION_CANCELLED),))

