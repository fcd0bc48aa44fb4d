"""The mission-transfer client, sans-IO: upload, download, clear, set current, and single commands.

Theory of operation
-------------------
:class:`MissionClient` talks to one vehicle (system, component) and runs one operation at a time,
as MAVSDK's mission-transfer client does: each operation is a *work item* (:class:`UploadWork` in
:mod:`~lavlink.mavlink.upload_work`, :class:`DownloadWork` and :class:`ClearWork` in
:mod:`~lavlink.mavlink.download_work`, :class:`CommandWork` and :class:`SetCurrentWork` in
:mod:`~lavlink.mavlink.command_work`, their base in :mod:`~lavlink.mavlink.work`) with its own
states; this module holds the client that runs them, and every name the tests import from it. A received message, or an expired deadline, is first *classified* by the work item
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
- **A vehicle still sending us a download**: PX4 answers a count with ERROR while a download of
  ours is open, which it stays for 5 s after our final ACK was lost; such an ERROR is met with
  OPERATION_CANCELLED (ending it) and the count again, at most ``BUSY_RECOUNTS`` times.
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

import logging
from collections.abc import Sequence
from typing import Any

from lavlink.mavlink.command_work import CommandWork, SetCurrentWork
from lavlink.mavlink.download_work import ClearWork, DownloadWork
from lavlink.mavlink.items import MissionItem, MissionType, check_sequence, item_problem
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import (
    NOTHING,
    Operation,
    Step,
    TransferConfig,
    TransferDone,
    default_mav,
    peer_of,
    mission_type_of,
)
from lavlink.mavlink.upload_work import UploadWork
from lavlink.mavlink.work import (
    COMMAND_RESULTS,
    SET_CURRENT_COMMAND_ATTEMPTS,
    SET_CURRENT_LEGACY_ATTEMPTS,
    STALL_SILENCES,
    Work,
    _Target,
)

log = logging.getLogger(__name__)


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

    def set_current(self, seq: int, now: float, *, vehicle_seq: int | None = None, command: bool = True) -> Step:
        """Make ``seq`` the current item (DO_SET_MISSION_CURRENT, then MISSION_SET_CURRENT;
        ``command=False``: MISSION_SET_CURRENT only, as PX4 wants); ``vehicle_seq`` is the item the
        vehicle reported last, if known."""
        if seq < 0:
            return self._refuse(Operation.SET_CURRENT, MissionType.MISSION, MissionResult.INVALID_SEQUENCE)
        return self._begin(SetCurrentWork(self._target, seq, vehicle_seq, command=command), now)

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

__all__ = [
    "ALL_WORK", "COMMAND_RESULTS", "ClearWork", "CommandWork", "DownloadWork", "MissionClient",
    "SET_CURRENT_COMMAND_ATTEMPTS", "SET_CURRENT_LEGACY_ATTEMPTS", "STALL_SILENCES", "SetCurrentWork",
    "UploadWork", "Work",
]
