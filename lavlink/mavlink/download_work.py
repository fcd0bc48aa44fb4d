"""The download and clear operations of the transfer client.

A download is MISSION_REQUEST_LIST, then each item in turn, and this side sends the final ACK; a
clear is MISSION_CLEAR_ALL until its MISSION_ACK.
"""

from __future__ import annotations

import enum
from typing import Any

from lavlink.mavlink.items import MissionItem, MissionType
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import NOTHING, Operation, Step, TransferProgress
from lavlink.mavlink.work import Work, _Target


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

