"""The mission-transfer client, sans-IO: upload, download, clear, set current, and single commands.

Theory of operation
-------------------
:class:`MissionClient` talks to one vehicle (system, component) and runs one operation at a time,
as MAVSDK's mission-transfer client does: each operation is a *work item* (:class:`UploadWork`,
:class:`DownloadWork`, :class:`ClearWork`, :class:`SetCurrentWork`, :class:`CommandWork`) with its
own states. A received message, or an expired deadline, is first *classified* by the work item
into one of its events — the guards (is this request for item 0? have all items been asked
for?) live in ``classify`` — and then looked up in the work item's ``TRANSITIONS`` table::

    (state, event) -> (next state, action)

The table is the whole state diagram: a pair that is not in it is a stray input, logged and
ignored. Actions only produce the messages to send; they never choose the next state. The tests
walk every row of every table.

What the tables encode, beyond the MAVLink mission protocol's happy path (each learnt from a real
autopilot, see ``../shared/MAVLINK-notes.md``):

- **The vehicle drives an upload.** After MISSION_COUNT, items are sent only when requested; a
  silence is waited out (the vehicle re-requests: ArduPilot every 1 s, PX4 every 0.25 s), never
  answered with an unasked item that the vehicle would NACK. :data:`STALL_SILENCES` silences in a
  row mean the vehicle has stopped asking (a link cut; ArduPilot gives an upload up after 8 s
  without an item): MISSION_COUNT again restarts the upload, on a vehicle that still receives or
  one that gave up.
- **INVALID_SEQUENCE is not final.** ArduPilot NACKs an item it did not expect with MISSION_ACK 13
  and keeps the transfer open; the upload goes on.
- **No splices.** A request for a later item before item 0 belongs to an older, abandoned transfer
  whose count for ours was lost: answering it would splice two plans. It is not answered, and an
  ACCEPTED that precedes every request is the late answer to an older upload.
- **A lost final ACK**: after a silence the last item is sent once more (PX4 and a vehicle still
  waiting for it answer with the ACK), and after a second silence MISSION_COUNT (an upload of the
  same items is idempotent). An idle ArduPilot answers the repeated item with MISSION_ACK ERROR
  (``GCS_MAVLINK::handle_mission_item``: "not receiving"), which is no verdict on our upload: it
  either completed (its ACK lost) or refused the last item (its NACK lost), so MISSION_COUNT goes
  out at once. Found by ``bench mission`` against the real ArduPlane at 20 % loss: an upload that
  had taken reported ERROR.
- **Set current** tries MAV_CMD_DO_SET_MISSION_CURRENT (twice) and falls back to the legacy
  MISSION_SET_CURRENT, confirmed by MISSION_CURRENT — but not when the vehicle already reported
  that item before: MISSION_CURRENT streams, so a report of the same seq proves nothing, and on
  ArduPilot only a set-current makes it read a rewritten current item again.

Every item is checked (:func:`~lavlink.mavlink.items.item_problem`) before MISSION_COUNT goes out.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_DO_SET_MISSION_CURRENT,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_IN_PROGRESS,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
)
from lavlink.mavlink.items import MissionItem, MissionType, check_sequence, item_problem
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import (
    NOTHING,
    Operation,
    Step,
    TransferConfig,
    TransferDone,
    TransferProgress,
    default_mav,
    mission_type_of,
    peer_of,
)

log = logging.getLogger(__name__)

#: MAV_RESULT of a COMMAND_ACK -> the result a command operation ends with (6 is MAV_RESULT_CANCELLED,
#: which only development.xml defines: the dialect, built on common.xml, has no name for it)
COMMAND_RESULTS = {MAV_RESULT_ACCEPTED: MissionResult.ACCEPTED, MAV_RESULT_TEMPORARILY_REJECTED: MissionResult.DENIED,
                   MAV_RESULT_DENIED: MissionResult.DENIED, MAV_RESULT_UNSUPPORTED: MissionResult.UNSUPPORTED,
                   MAV_RESULT_FAILED: MissionResult.ERROR, 6: MissionResult.OPERATION_CANCELLED}
#: DO_SET_MISSION_CURRENT is sent this many times before the fallback to MISSION_SET_CURRENT: a
#: vehicle that silently ignores the command must not cost the whole retry budget.
SET_CURRENT_COMMAND_ATTEMPTS = 2
#: ... and MISSION_SET_CURRENT at most this many times (the vehicle's MISSION_CURRENT streams at
#: about 1 Hz, so a confirmation that has not come after three waits is not coming)
SET_CURRENT_LEGACY_ATTEMPTS = 3
#: waits in a row without a request after which an upload starts over: one lost re-request is
#: common on a lossy link (ArduPilot re-requests every second), three in a row are not
STALL_SILENCES = 3


class _Target:
    """What every work item needs: the vehicle's ids, the settings, the dialect."""

    def __init__(self, system: int, component: int, config: TransferConfig, mav: Any) -> None:
        self.system, self.component, self.config, self.mav = system, component, config, mav


class Work:
    """One operation. Subclasses define ``State``, ``Event``, ``TRANSITIONS``, ``classify`` and
    the actions the table names (methods ``_<action>(msg, now) -> Step``)."""

    operation: ClassVar[Operation]
    TRANSITIONS: ClassVar[Mapping[tuple[Any, Any], tuple[Any, str]]]

    def __init__(self, target: _Target, mission_type: MissionType) -> None:
        self.t = target
        self.mission_type = MissionType(mission_type)
        self.state: Any = None
        self.result: MissionResult | None = None
        self.items: tuple[MissionItem, ...] = ()
        self.deadline: float | None = None
        self.retries = 0
        self._last: Any = None      # what a timeout resends

    @property
    def done(self) -> bool:
        return self.state is type(self.state).DONE

    # -- driving the table --
    def fire(self, event: Any, msg: Any, now: float) -> Step:
        """Apply one event: the table gives the next state and the action to run."""
        entry = self.TRANSITIONS.get((self.state, event))
        if entry is None:
            log.debug("%s: %s ignored in %s", self.operation.value, event, self.state)
            return NOTHING
        next_state, action = entry
        step: Step = getattr(self, "_" + action)(msg, now)
        self.state = next_state
        if self.done:
            self.deadline = None
        return step

    def classify(self, msg: Any) -> Any:
        raise NotImplementedError

    def expire(self, now: float) -> Any:
        """The event an expired deadline is: ``TIMEOUT`` while retries last, then ``GIVE_UP``."""
        self.retries += 1
        return self.Event.GIVE_UP if self.retries > self.t.config.retries else self.Event.TIMEOUT  # type: ignore[attr-defined]

    # -- shared actions --
    def _ignore(self, msg: Any, now: float) -> Step:
        return NOTHING

    def _resend(self, msg: Any, now: float) -> Step:
        self.deadline = now + self._wait_s()
        return Step((self._last,)) if self._last is not None else NOTHING

    def _give_up(self, msg: Any, now: float) -> Step:
        log.info("%s of %s timed out after %d retries", self.operation.value, self.mission_type.name,
                 self.t.config.retries)
        self.result = MissionResult.TIMEOUT
        return NOTHING

    def _cancel(self, msg: Any, now: float) -> Step:
        self.result = MissionResult.CANCELLED
        return NOTHING

    def _refused(self, msg: Any, now: float) -> Step:
        self.result = MissionResult.from_ack(int(msg.type))
        return NOTHING

    def _wait_s(self) -> float:
        return self.t.config.timeout_s

    def _send_last(self, msg: Any, now: float, wait_s: float | None = None) -> Step:
        self._last = msg
        self.deadline = now + (self._wait_s() if wait_s is None else wait_s)
        return Step((msg,))

    def _ack(self, code: MissionResult) -> Any:
        return self.t.mav.MAVLink_mission_ack_message(self.t.system, self.t.component, int(code),
                                                      int(self.mission_type))


# --- upload ------------------------------------------------------------------------------------------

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


# --- download ----------------------------------------------------------------------------------------

class DownloadWork(Work):
    """MISSION_REQUEST_LIST, then each item in turn; this side sends the final ACK."""

    operation = Operation.DOWNLOAD

    class State(enum.Enum):
        LIST_SENT = "request list sent: waiting for the count"
        ITEMS = "requesting items"
        DONE = "done"

    class Event(enum.Enum):
        COUNT = "a count of one or more items"
        COUNT_EMPTY = "a count of 0"
        COUNT_AGAIN = "the count again before any item (our resend crossed it)"
        ITEM = "the expected item, not the last"
        ITEM_LAST = "the expected item, the last"
        ITEM_DUPLICATE = "an item already received"
        ITEM_AHEAD = "an item beyond the expected one"
        ACK = "a MISSION_ACK (DENIED while the vehicle receives an upload, ...)"
        TIMEOUT = "silence, retries left"
        GIVE_UP = "silence, no retries left"
        CANCEL = "cancelled by the caller"

    S, E = State, Event
    TRANSITIONS = {
        (S.LIST_SENT, E.COUNT): (S.ITEMS, "start_items"),
        (S.LIST_SENT, E.COUNT_EMPTY): (S.DONE, "empty"),
        (S.LIST_SENT, E.ACK): (S.DONE, "nack"),
        (S.LIST_SENT, E.TIMEOUT): (S.LIST_SENT, "resend"),
        (S.LIST_SENT, E.GIVE_UP): (S.DONE, "give_up"),
        (S.LIST_SENT, E.CANCEL): (S.DONE, "cancel"),
        (S.ITEMS, E.ITEM): (S.ITEMS, "store"),
        (S.ITEMS, E.ITEM_LAST): (S.DONE, "store_last"),
        (S.ITEMS, E.ITEM_DUPLICATE): (S.ITEMS, "ignore"),
        (S.ITEMS, E.ITEM_AHEAD): (S.ITEMS, "request_expected"),
        (S.ITEMS, E.COUNT_AGAIN): (S.ITEMS, "request_expected"),
        (S.ITEMS, E.ACK): (S.DONE, "nack"),
        (S.ITEMS, E.TIMEOUT): (S.ITEMS, "resend"),
        (S.ITEMS, E.GIVE_UP): (S.DONE, "give_up_items"),
        (S.ITEMS, E.CANCEL): (S.DONE, "cancel_items"),
    }
    del S, E

    def __init__(self, target: _Target, mission_type: MissionType) -> None:
        super().__init__(target, mission_type)
        self._count = 0
        self._received: list[MissionItem] = []

    def start(self, now: float) -> Step:
        self.state = self.State.LIST_SENT
        t = self.t
        return self._send_last(t.mav.MAVLink_mission_request_list_message(t.system, t.component,
                                                                          int(self.mission_type)), now)

    def classify(self, msg: Any) -> Event | None:
        E = self.Event
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            if self.state is self.State.ITEMS:
                return E.COUNT_AGAIN if int(msg.count) == self._count and not self._received else None
            return E.COUNT if int(msg.count) > 0 else E.COUNT_EMPTY
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            seq, expected = int(msg.seq), len(self._received)
            if seq < expected:
                return E.ITEM_DUPLICATE
            if seq > expected:
                return E.ITEM_AHEAD
            return E.ITEM_LAST if expected == self._count - 1 else E.ITEM
        if kind == "MISSION_ACK":
            return E.ACK
        return None

    def _wait_s(self) -> float:
        return self.t.config.item_timeout_s if self.state is self.State.ITEMS else self.t.config.timeout_s

    def _progress(self) -> tuple[TransferProgress, ...]:
        return (TransferProgress(self.operation, self.mission_type, len(self._received), self._count),)

    def _request_expected(self, msg: Any, now: float) -> Step:
        t = self.t
        req = t.mav.MAVLink_mission_request_int_message(t.system, t.component, len(self._received),
                                                        int(self.mission_type))
        return self._send_last(req, now, t.config.item_timeout_s)

    # -- actions --
    def _start_items(self, msg: Any, now: float) -> Step:
        self._count, self.retries = int(msg.count), 0
        return Step(events=self._progress()) + self._request_expected(msg, now)

    def _empty(self, msg: Any, now: float) -> Step:
        self.result, self.items = MissionResult.ACCEPTED, ()
        return Step((self._ack(MissionResult.ACCEPTED),))

    def _store(self, msg: Any, now: float) -> Step:
        self._received.append(MissionItem.from_message(msg))
        self.retries = 0
        return Step(events=self._progress()) + self._request_expected(msg, now)

    def _store_last(self, msg: Any, now: float) -> Step:
        self._received.append(MissionItem.from_message(msg))
        self.result, self.items = MissionResult.ACCEPTED, tuple(self._received)
        return Step((self._ack(MissionResult.ACCEPTED),), self._progress())

    def _nack(self, msg: Any, now: float) -> Step:
        result = MissionResult.from_ack(int(msg.type))
        # the side that receives the items sends the final ACK: an ACCEPTED from the vehicle is wrong
        self.result = MissionResult.PROTOCOL_ERROR if result is MissionResult.ACCEPTED else result
        return NOTHING

    def _give_up_items(self, msg: Any, now: float) -> Step:
        self._give_up(msg, now)
        return Step((self._ack(MissionResult.OPERATION_CANCELLED),))

    def _cancel_items(self, msg: Any, now: float) -> Step:
        self._cancel(msg, now)
        return Step((self._ack(MissionResult.OPERATION_CANCELLED),))


# --- clear -------------------------------------------------------------------------------------------

class ClearWork(Work):
    """MISSION_CLEAR_ALL until its MISSION_ACK."""

    operation = Operation.CLEAR

    class State(enum.Enum):
        SENT = "clear sent"
        DONE = "done"

    class Event(enum.Enum):
        ACK = "a MISSION_ACK"
        TIMEOUT = "silence, retries left"
        GIVE_UP = "silence, no retries left"
        CANCEL = "cancelled by the caller"

    S, E = State, Event
    TRANSITIONS = {
        (S.SENT, E.ACK): (S.DONE, "refused"),    # the ACK's code is the result, ACCEPTED included
        (S.SENT, E.TIMEOUT): (S.SENT, "resend"),
        (S.SENT, E.GIVE_UP): (S.DONE, "give_up"),
        (S.SENT, E.CANCEL): (S.DONE, "cancel"),
    }
    del S, E

    def start(self, now: float) -> Step:
        self.state = self.State.SENT
        t = self.t
        return self._send_last(t.mav.MAVLink_mission_clear_all_message(t.system, t.component,
                                                                       int(self.mission_type)), now)

    def classify(self, msg: Any) -> Event | None:
        return self.Event.ACK if msg.get_type() == "MISSION_ACK" else None


# --- commands ----------------------------------------------------------------------------------------

class CommandWork(Work):
    """One COMMAND_LONG until its COMMAND_ACK (resent with a growing ``confirmation``)."""

    operation = Operation.COMMAND

    class State(enum.Enum):
        SENT = "command sent"
        DONE = "done"

    class Event(enum.Enum):
        ACK_ACCEPTED = "COMMAND_ACK ACCEPTED"
        ACK_IN_PROGRESS = "COMMAND_ACK IN_PROGRESS"
        ACK_REFUSED = "COMMAND_ACK with any other result"
        TIMEOUT = "silence, retries left"
        GIVE_UP = "silence, no retries left"
        CANCEL = "cancelled by the caller"

    S, E = State, Event
    TRANSITIONS = {
        (S.SENT, E.ACK_ACCEPTED): (S.DONE, "command_done"),
        (S.SENT, E.ACK_IN_PROGRESS): (S.SENT, "wait"),
        (S.SENT, E.ACK_REFUSED): (S.DONE, "command_done"),
        (S.SENT, E.TIMEOUT): (S.SENT, "send_command"),
        (S.SENT, E.GIVE_UP): (S.DONE, "give_up"),
        (S.SENT, E.CANCEL): (S.DONE, "cancel"),
    }
    del S, E

    def __init__(self, target: _Target, command: int, params: Sequence[float]) -> None:
        super().__init__(target, MissionType.MISSION)
        if len(params) > 7:
            raise ValueError("a COMMAND_LONG has 7 parameters")
        self.command = int(command)
        self.params = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        self._confirmation = 0

    def start(self, now: float) -> Step:
        self.state = self.State.SENT
        return self._send_command(None, now)

    def classify(self, msg: Any) -> Event | None:
        if msg.get_type() != "COMMAND_ACK" or int(msg.command) != self.command:
            return None
        code = int(msg.result)
        if code == MAV_RESULT_ACCEPTED:
            return self.Event.ACK_ACCEPTED
        return self.Event.ACK_IN_PROGRESS if code == MAV_RESULT_IN_PROGRESS else self.Event.ACK_REFUSED

    def _send_command(self, msg: Any, now: float) -> Step:
        t = self.t
        cmd = t.mav.MAVLink_command_long_message(t.system, t.component, self.command, self._confirmation,
                                                 *self.params)
        # confirmation counts the resends of one command (0 the first time), as the spec asks
        self._confirmation = min(self._confirmation + 1, 255)
        return self._send_last(cmd, now)

    def _wait(self, msg: Any, now: float) -> Step:
        self.deadline = now + self._wait_s()
        return NOTHING

    def _command_done(self, msg: Any, now: float) -> Step:
        code = int(msg.result)
        self.result = COMMAND_RESULTS.get(code, MissionResult.PROTOCOL_ERROR)
        if self.result is not MissionResult.ACCEPTED:
            log.info("command %d refused: MAV_RESULT %d", self.command, code)
        return NOTHING


class SetCurrentWork(CommandWork):
    """MAV_CMD_DO_SET_MISSION_CURRENT, falling back to MISSION_SET_CURRENT (confirmed by
    MISSION_CURRENT) when the command is refused or unanswered."""

    operation = Operation.SET_CURRENT

    class State(enum.Enum):
        SENT = "DO_SET_MISSION_CURRENT sent"
        LEGACY_SENT = "MISSION_SET_CURRENT sent: waiting for MISSION_CURRENT"
        DONE = "done"

    class Event(enum.Enum):
        ACK_ACCEPTED = "COMMAND_ACK ACCEPTED"
        ACK_IN_PROGRESS = "COMMAND_ACK IN_PROGRESS"
        ACK_REFUSED = "COMMAND_ACK with any other result"
        CURRENT_REACHED = "MISSION_CURRENT reports the seq asked for"
        TIMEOUT = "silence, retries left"
        FALLBACK = "the command went unanswered twice"
        GIVE_UP = "silence, no retries left"
        CANCEL = "cancelled by the caller"

    S, E = State, Event
    TRANSITIONS = {
        (S.SENT, E.ACK_ACCEPTED): (S.DONE, "command_done"),
        (S.SENT, E.ACK_IN_PROGRESS): (S.SENT, "wait"),
        (S.SENT, E.ACK_REFUSED): (S.LEGACY_SENT, "send_legacy"),
        (S.SENT, E.TIMEOUT): (S.SENT, "send_command"),
        (S.SENT, E.FALLBACK): (S.LEGACY_SENT, "send_legacy"),
        (S.SENT, E.CANCEL): (S.DONE, "cancel"),
        (S.LEGACY_SENT, E.CURRENT_REACHED): (S.DONE, "current_reached"),
        (S.LEGACY_SENT, E.TIMEOUT): (S.LEGACY_SENT, "resend"),
        (S.LEGACY_SENT, E.GIVE_UP): (S.DONE, "give_up"),
        (S.LEGACY_SENT, E.CANCEL): (S.DONE, "cancel"),
    }
    del S, E

    def __init__(self, target: _Target, seq: int, vehicle_seq: int | None = None) -> None:
        super().__init__(target, MAV_CMD_DO_SET_MISSION_CURRENT, (float(seq),))
        self.seq = seq
        self._confirms = vehicle_seq != seq   # a stream of the seq it had says nothing

    def classify(self, msg: Any) -> Event | None:
        if msg.get_type() == "MISSION_CURRENT":
            return self.Event.CURRENT_REACHED if int(msg.seq) == self.seq and self._confirms else None
        return super().classify(msg)  # type: ignore[return-value]

    def expire(self, now: float) -> Event:
        event = super().expire(now)
        if self.state is self.State.SENT and (event is self.Event.GIVE_UP
                                              or self.retries >= SET_CURRENT_COMMAND_ATTEMPTS):
            return self.Event.FALLBACK
        if self.state is self.State.LEGACY_SENT and self.retries >= SET_CURRENT_LEGACY_ATTEMPTS:
            return self.Event.GIVE_UP
        return event  # type: ignore[return-value]

    def _send_legacy(self, msg: Any, now: float) -> Step:
        log.debug("DO_SET_MISSION_CURRENT not accepted; falling back to MISSION_SET_CURRENT")
        self.retries = 0
        t = self.t
        return self._send_last(t.mav.MAVLink_mission_set_current_message(t.system, t.component, self.seq), now)

    def _current_reached(self, msg: Any, now: float) -> Step:
        self.result = MissionResult.ACCEPTED
        return NOTHING


# --- the client --------------------------------------------------------------------------------------

class MissionClient:
    """The transfer client for one target (system, component): one operation at a time."""

    def __init__(self, target_system: int, target_component: int, *, config: TransferConfig | None = None,
                 mav: Any = None) -> None:
        self.target_system = target_system
        self.target_component = target_component
        self.config = config or TransferConfig()
        self._target = _Target(target_system, target_component, self.config,
                               mav if mav is not None else default_mav())
        self._work: Work | None = None

    @property
    def busy(self) -> bool:
        return self._work is not None

    @property
    def work(self) -> Work | None:
        """The operation under way (its ``state`` is one of its ``State`` members)."""
        return self._work

    @property
    def deadline(self) -> float | None:
        """When :meth:`poll` must be called next (None when idle)."""
        return self._work.deadline if self._work is not None else None

    # -- starting operations --
    def upload(self, items: Sequence[MissionItem], now: float, mission_type: MissionType | None = None) -> Step:
        """Start an upload. Items that are empty, badly numbered, of mixed types or not sendable
        (:func:`~lavlink.mavlink.items.item_problem`) are refused before anything is sent."""
        items = tuple(items)
        mtype = MissionType(mission_type if mission_type is not None else (items[0].mission_type if items else 0))
        if not items:
            return self._refuse(Operation.UPLOAD, mtype, MissionResult.NO_ITEMS)
        if not check_sequence(items) or any(it.mission_type != mtype for it in items):
            return self._refuse(Operation.UPLOAD, mtype, MissionResult.INVALID_SEQUENCE)
        for it in items:
            problem = item_problem(it)
            if problem is not None:
                log.warning("upload refused before sending: item %d: %s", it.seq, problem)
                return self._refuse(Operation.UPLOAD, mtype, MissionResult.INVALID)
        return self._begin(UploadWork(self._target, items, mtype), now)

    def download(self, mission_type: MissionType, now: float) -> Step:
        return self._begin(DownloadWork(self._target, MissionType(mission_type)), now)

    def clear(self, mission_type: MissionType, now: float) -> Step:
        return self._begin(ClearWork(self._target, MissionType(mission_type)), now)

    def set_current(self, seq: int, now: float, *, vehicle_seq: int | None = None) -> Step:
        """Make ``seq`` the current item (DO_SET_MISSION_CURRENT, then MISSION_SET_CURRENT);
        ``vehicle_seq`` is the item the vehicle reported last, if known."""
        if seq < 0:
            return self._refuse(Operation.SET_CURRENT, MissionType.MISSION, MissionResult.INVALID_SEQUENCE)
        return self._begin(SetCurrentWork(self._target, seq, vehicle_seq), now)

    def command(self, command: int, params: Sequence[float], now: float) -> Step:
        """Send one COMMAND_LONG (up to 7 params) until its COMMAND_ACK."""
        return self._begin(CommandWork(self._target, command, params), now)

    def command_message(self, command: int, params: Sequence[float]) -> Any:
        """A COMMAND_LONG to send once, unacknowledged (when there is no time to wait for an ACK)."""
        t = self._target
        values = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        return t.mav.MAVLink_command_long_message(t.system, t.component, int(command), 0, *values)

    def cancel(self, now: float) -> Step:
        """Abandon the operation; an upload or download tells the vehicle (OPERATION_CANCELLED)."""
        if self._work is None:
            return NOTHING
        return self._settle(self._work.fire(self._work.Event.CANCEL, None, now))  # type: ignore[attr-defined]

    # -- input --
    def receive(self, msg: Any, now: float) -> Step:
        """Feed one received message; anything that is not part of the operation is ignored."""
        work = self._work
        if work is None or msg is None:
            return NOTHING
        src_sys, src_comp = peer_of(msg)
        if src_sys != self.target_system or (self.target_component and src_comp != self.target_component):
            return NOTHING
        kind = msg.get_type()
        if kind.startswith("MISSION_") and kind != "MISSION_CURRENT" and mission_type_of(msg) != work.mission_type:
            return NOTHING
        try:
            event = work.classify(msg)
            if event is None:
                return NOTHING
            return self._settle(work.fire(event, msg, now))
        except (AttributeError, TypeError, ValueError, OverflowError) as exc:   # a malformed message must not kill us
            log.warning("dropping malformed %s: %s", kind, exc)
            return NOTHING

    def poll(self, now: float) -> Step:
        """Handle an expired deadline: resend, wait on, or give up with TIMEOUT."""
        work = self._work
        if work is None or work.deadline is None or now < work.deadline:
            return NOTHING
        return self._settle(work.fire(work.expire(now), None, now))

    # -- helpers --
    def _begin(self, work: Work, now: float) -> Step:
        if self._work is not None:
            return self._refuse(work.operation, work.mission_type, MissionResult.BUSY)
        self._work = work
        return work.start(now)  # type: ignore[attr-defined, no-any-return]

    def _settle(self, step: Step) -> Step:
        work = self._work
        if work is None or not work.done:
            return step
        self._work = None
        assert work.result is not None
        return step + Step(events=(TransferDone(work.operation, work.mission_type, work.result, work.items),))

    @staticmethod
    def _refuse(op: Operation, mtype: MissionType, result: MissionResult) -> Step:
        return Step(events=(TransferDone(op, mtype, result),))


ALL_WORK: tuple[type[Work], ...] = (UploadWork, DownloadWork, ClearWork, CommandWork, SetCurrentWork)
