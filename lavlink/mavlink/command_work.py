"""Single commands and set-current, as operations of the transfer client.

A command is one COMMAND_LONG until its COMMAND_ACK. Set-current tries MAV_CMD_DO_SET_MISSION_CURRENT
and falls back to the legacy MISSION_SET_CURRENT, confirmed by MISSION_CURRENT (see
:mod:`lavlink.mavlink.client`).
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Sequence
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_DO_SET_MISSION_CURRENT,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_IN_PROGRESS,
)
from lavlink.mavlink.items import MissionType
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import NOTHING, Operation, Step
from lavlink.mavlink.work import (
    COMMAND_RESULTS,
    SET_CURRENT_COMMAND_ATTEMPTS,
    SET_CURRENT_LEGACY_ATTEMPTS,
    Work,
    _Target,
)

log = logging.getLogger(__name__)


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

    def __init__(self, target: _Target, seq: int, vehicle_seq: int | None = None, *, command: bool = True) -> None:
        super().__init__(target, MAV_CMD_DO_SET_MISSION_CURRENT, (float(seq),))
        self.seq = seq
        self._confirms = vehicle_seq != seq   # a stream of the seq it had says nothing
        # False: straight to MISSION_SET_CURRENT (PX4's commander answers the command UNSUPPORTED)
        self._command_first = command

    def start(self, now: float) -> Step:
        if self._command_first:
            return super().start(now)
        self.state = self.State.LEGACY_SENT
        return self._send_legacy(None, now)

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
        if self._command_first:
            log.debug("DO_SET_MISSION_CURRENT not accepted; falling back to MISSION_SET_CURRENT")
        self.retries = 0
        t = self.t
        return self._send_last(t.mav.MAVLink_mission_set_current_message(t.system, t.component, self.seq), now)

    def _current_reached(self, msg: Any, now: float) -> Step:
        self.result = MissionResult.ACCEPTED
        return NOTHING

