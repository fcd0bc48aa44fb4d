"""What every operation of the transfer client shares: the target, the work-item base, the constants.

A work item (:class:`Work`) is one operation of :class:`~lavlink.mavlink.client.MissionClient`: its
``State`` and ``Event`` enums, its ``TRANSITIONS`` table ``(state, event) -> (next state, action)``,
``classify`` (a received message -> one of its events, the guards included) and the actions the
table names. :meth:`Work.fire` is the whole interpreter. The operations themselves live beside this
module: :mod:`~lavlink.mavlink.upload_work`, :mod:`~lavlink.mavlink.download_work` (download and
clear) and :mod:`~lavlink.mavlink.command_work` (commands and set-current).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any, ClassVar

from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
)
from lavlink.mavlink.items import MissionItem, MissionType
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import NOTHING, Operation, Step, TransferConfig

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
#: ERRORs to a count met with OPERATION_CANCELLED and the count again (PX4 answers a count with
#: ERROR while a transfer of ours is still open there: a download whose final ACK was lost)
BUSY_RECOUNTS = 3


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

