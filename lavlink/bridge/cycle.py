"""The upload cycle, sans-IO: put a plan on the vehicle, make it current, and keep the vehicle safe.

Theory of operation
-------------------
A plan becomes the vehicle's in up to five steps, each but the confirmation an operation of one
:class:`~lavlink.mavlink.client.MissionClient`:

1. **hold** — only on an autopilot that writes uploads in place (ArduPilot), only while it flies
   AUTO, and only when it could finish the item it is flying before the write is done
   (:attr:`CyclePlan.hold_first`): DO_SET_MODE to the hold mode (ArduPlane LOITER). ArduPilot flies a
   cached copy of its current item, so a write cannot change it; but when it moves on it reads the
   storage, which during the write holds part of the new plan and part of the old (or, truncated,
   nothing: RTL). Holding keeps it from reading a half-written mission.
2. **write** — the upload, retried after ``backoff_s`` up to ``attempts`` times. An unheld write is
   watched: should the vehicle move on to another item meanwhile (MISSION_CURRENT), the write is
   abandoned, the vehicle held, and the write begun again.
3. **confirm** — only on an autopilot whose navigator checks a mission after ACCEPTING it (PX4,
   :attr:`~lavlink.mavlink.autopilot.Autopilot.checks_after_accept`): wait for its verdict
   (:class:`~lavlink.mavlink.flight_check.FlightCheck`: MISSION_CURRENT's ``mission_state``, and the
   reason from an EVENT or STATUSTEXT). A plan it refuses ends the cycle ``REFUSED``: the vehicle
   holds it but will not fly it, and it is never reported ACCEPTED. PX4 makes an item flagged
   ``current`` in the upload the current one, so the verdict's MISSION_CURRENT usually already shows
   the waypoint to continue from, and step 4 is skipped.
4. **set current** — the waypoint to continue from (DO_SET_MISSION_CURRENT, then the legacy
   message; on PX4 the legacy message alone), retried on its own: the plan is already on the vehicle.
5. **resume** — DO_SET_MODE back to AUTO, if this cycle (or an earlier one) held the vehicle and
   the operator has not chosen another mode since.

When the write or the set-current fails for good, and :attr:`CyclePlan.secure_on_failure` says the
vehicle may now fly something unsafe (a partial mission, or a plan in force that no longer clears
the threats), the cycle **secures** the vehicle: it commands the hold mode and ends ``HELD``. A
set-current that fails on an atomic autopilot (PX4) secures nothing: the vehicle already flies the
new plan, from the same index as before (``MissionBase::updateMavlinkMission``), so the cycle
ends ``ACCEPTED_NOT_CURRENT`` and the bridge does not retry it every few seconds.

The table :data:`TRANSITIONS` maps (state, event) to (next state, action). Events are classified
from the inner operations' results and from what the vehicle reports (its mode, its current item);
the guards (attempts left? held?) live in the classification, so the table is the whole diagram.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from lavlink.mavlink.autopilot import Autopilot
from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_DO_SET_MODE, MISSION_STATE_NO_MISSION
from lavlink.mavlink.client import MissionClient
from lavlink.mavlink.flight_check import FlightCheck, FlightVerdict, Verdict
from lavlink.mavlink.items import MissionItem
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import NOTHING, Operation, Step, TransferDone

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CyclePlan:
    """What one cycle is to do."""

    items: tuple[MissionItem, ...]
    current_seq: int               # the item to continue from
    autopilot: Autopilot           # its modes
    hold_first: bool = False       # hold the vehicle before writing (see the module docstring)
    watch_advance: bool = False    # an unheld in-place write: hold at once if the vehicle moves on
    resume: bool = False           # the vehicle is held by lavlink already: resume AUTO when done
    secure_on_failure: bool = False
    attempts: int = 4              # writes at most
    backoff_s: float = 0.5         # before the second write; doubling after each failure
    current_attempts: int = 2      # set-current operations at most
    confirm_settle_s: float = 0.5  # a MISSION_CURRENT this soon after the ACK may describe the old mission
    confirm_timeout_s: float = 3.0  # no verdict by then: UNCONFIRMED (an autopilot that reports no state)

    @property
    def confirm(self) -> bool:
        return self.autopilot.checks_after_accept

    @property
    def upload_items(self) -> tuple[MissionItem, ...]:
        """What goes over the wire: on PX4 the item to continue from flagged ``current``."""
        if not self.autopilot.current_in_upload:
            return self.items
        return tuple(replace(it, current=int(it.seq == self.current_seq)) for it in self.items)


class CycleResult(enum.Enum):
    ACCEPTED = "the plan is on the vehicle and current"
    ACCEPTED_NOT_CURRENT = "the plan is on the vehicle but could not be made current"
    REFUSED = "the vehicle ACCEPTED the upload, then refused to fly the plan"
    HELD = "the upload failed; the vehicle was put in its hold mode"
    FAILED = "the upload failed"
    CANCELLED = "cancelled (the bridge is stopping)"


@dataclass(frozen=True)
class CycleDone:
    """How a cycle ended. ``held``: the vehicle is in its hold mode, put there by lavlink."""

    result: CycleResult
    upload: MissionResult           # the last write's result
    attempts: int                   # writes made
    held: bool
    accepted_s: float | None = None  # the vehicle ACKed the upload
    current_s: float | None = None   # ... and confirmed the current item
    note: str = ""
    refusal: str = ""                # REFUSED: the vehicle's reason, in its words ("" if it gave none)


class State(enum.Enum):
    HOLDING = "hold mode commanded, before the write"
    WRITING = "upload under way"
    CONFIRMING = "upload ACCEPTED: waiting for the vehicle's verdict on flying it"
    SETTING_CURRENT = "set-current under way"
    RESUMING = "AUTO commanded"
    BACKOFF = "waiting before the next write"
    SECURING = "hold mode commanded after a failure"
    DONE = "done"


class Event(enum.Enum):
    HOLD_OK = "the hold mode was accepted"
    HOLD_REFUSED = "the hold mode was refused or unanswered"
    WRITE_OK = "the upload was ACCEPTED"
    WRITE_OK_CHECK = "the upload was ACCEPTED; the vehicle checks it before flying it"
    VERDICT_FLOWN = "the vehicle will fly the plan (or said nothing against it); the current item to set"
    VERDICT_REFUSED = "the vehicle refuses to fly the plan"
    WRITE_FAILED = "the upload failed, writes left"
    WRITE_FAILED_LAST = "the upload failed, no writes left"
    ADVANCED = "the vehicle moved on to another item during an unheld in-place write"
    CURRENT_OK = "the current item was confirmed; nothing to resume"
    CURRENT_OK_HELD = "the current item was confirmed; the vehicle waits in the hold mode"
    CURRENT_OK_MODE_CHANGED = "the current item was confirmed; the operator chose another mode meanwhile"
    CURRENT_FAILED = "set-current failed, attempts left"
    CURRENT_FAILED_LAST = "set-current failed, no attempts left"
    RESUME_OK = "AUTO was accepted"
    RESUME_REFUSED = "AUTO was refused or unanswered"
    RETRY_HOLD = "backoff over; hold before writing"
    RETRY_WRITE = "backoff over; write"
    SECURE_OK = "the hold mode was accepted"
    SECURE_REFUSED = "the hold mode was refused or unanswered"
    CANCEL = "cancelled"


S, E = State, Event
TRANSITIONS: Mapping[tuple[State, Event], tuple[State, str]] = {
    (S.HOLDING, E.HOLD_OK): (S.WRITING, "write_held"),
    (S.HOLDING, E.HOLD_REFUSED): (S.WRITING, "write"),          # still better than not replanning
    (S.HOLDING, E.CANCEL): (S.DONE, "cancel"),
    (S.WRITING, E.WRITE_OK): (S.SETTING_CURRENT, "set_current"),
    (S.WRITING, E.WRITE_OK_CHECK): (S.CONFIRMING, "confirm"),
    (S.WRITING, E.WRITE_FAILED): (S.BACKOFF, "back_off"),
    (S.WRITING, E.WRITE_FAILED_LAST): (S.SECURING, "secure"),
    (S.WRITING, E.ADVANCED): (S.HOLDING, "abandon_and_hold"),
    (S.WRITING, E.CANCEL): (S.DONE, "cancel"),
    (S.CONFIRMING, E.VERDICT_FLOWN): (S.SETTING_CURRENT, "set_current"),
    (S.CONFIRMING, E.CURRENT_OK): (S.DONE, "accepted"),                 # already flies the item asked for
    (S.CONFIRMING, E.CURRENT_OK_HELD): (S.RESUMING, "resume"),
    (S.CONFIRMING, E.CURRENT_OK_MODE_CHANGED): (S.DONE, "accepted_operator_mode"),
    (S.CONFIRMING, E.VERDICT_REFUSED): (S.DONE, "refused"),
    (S.CONFIRMING, E.CANCEL): (S.DONE, "cancel"),
    (S.SETTING_CURRENT, E.CURRENT_OK): (S.DONE, "accepted"),
    (S.SETTING_CURRENT, E.CURRENT_OK_HELD): (S.RESUMING, "resume"),
    (S.SETTING_CURRENT, E.CURRENT_OK_MODE_CHANGED): (S.DONE, "accepted_operator_mode"),
    (S.SETTING_CURRENT, E.CURRENT_FAILED): (S.SETTING_CURRENT, "set_current"),
    (S.SETTING_CURRENT, E.CURRENT_FAILED_LAST): (S.SECURING, "secure"),
    (S.SETTING_CURRENT, E.CANCEL): (S.DONE, "cancel"),
    (S.RESUMING, E.RESUME_OK): (S.DONE, "resumed"),
    (S.RESUMING, E.RESUME_REFUSED): (S.DONE, "accepted_still_held"),   # on the vehicle and current
    (S.RESUMING, E.CANCEL): (S.DONE, "cancel"),
    (S.BACKOFF, E.RETRY_HOLD): (S.HOLDING, "hold"),
    (S.BACKOFF, E.RETRY_WRITE): (S.WRITING, "write"),
    (S.BACKOFF, E.CANCEL): (S.DONE, "cancel"),
    (S.SECURING, E.SECURE_OK): (S.DONE, "secured"),
    (S.SECURING, E.SECURE_REFUSED): (S.DONE, "failed"),
    (S.SECURING, E.CANCEL): (S.DONE, "cancel"),
}
del S, E


class UploadCycle:
    """One cycle for one plan (see the module docstring). Drive it like a transfer machine:
    ``start(now)``, then ``receive(msg, now)`` and ``poll(now)``; it ends with a :class:`CycleDone`."""

    def __init__(self, plan: CyclePlan, client: MissionClient, *, vehicle_mode: int | None = None,
                 vehicle_seq: int | None = None) -> None:
        self.plan = plan
        self.client = client
        self.state: State | None = None
        self.mode = vehicle_mode         # the vehicle's custom mode, from its heartbeats
        self.seq = vehicle_seq           # its current item, from MISSION_CURRENT
        self.held = plan.resume          # the vehicle is in the hold mode because of lavlink
        self.writes = 0
        self.current_tries = 0
        self.upload = MissionResult.ERROR
        self.accepted_s: float | None = None
        self.current_s: float | None = None
        self._watched_seq: int | None = None
        self._wake: float | None = None  # end of a backoff
        self._from: State | None = None  # the state the last transition left
        self._note = ""
        self._check: FlightCheck | None = None   # CONFIRMING: the vehicle's verdict
        self._reported: tuple[int, int] | None = None   # the last MISSION_CURRENT's (state, total) before it
        self.verdict: FlightVerdict | None = None

    # -- the machine's face --
    @property
    def done(self) -> bool:
        return self.state is State.DONE

    @property
    def deadline(self) -> float | None:
        check = self._check.deadline if self._check is not None and self.state is State.CONFIRMING else None
        times = [t for t in (self.client.deadline, self._wake, check) if t is not None]
        return min(times) if times else None

    def start(self, now: float) -> Step:
        first, action = (State.HOLDING, "hold") if self.plan.hold_first and not self.held else (State.WRITING, "write")
        self.state = first
        return self._settle(getattr(self, "_" + action)(now), now)

    def receive(self, msg: Any, now: float) -> Step:
        if self.done or msg is None:
            return NOTHING
        kind = msg.get_type()
        client = self.client
        if (msg.get_srcSystem(), msg.get_srcComponent()) == (client.target_system, client.target_component):
            if kind == "HEARTBEAT":
                self.mode = int(msg.custom_mode)
            elif kind == "MISSION_CURRENT":
                self.seq = int(msg.seq)
                if self.state is not State.CONFIRMING:
                    self._reported = (int(getattr(msg, "mission_state", 0)), int(getattr(msg, "total", 0)))
                if (self.state is State.WRITING and self._watched_seq is not None and self.seq != self._watched_seq):
                    return self._settle(self.fire(Event.ADVANCED, now), now)
        if self.state is State.CONFIRMING and self._check is not None:
            verdict = self._check.receive(msg, now)      # checks the sender itself (EVENT frames carry no ids)
            if verdict is not None:
                return self._settle(self.fire(self.classify_verdict(verdict), now), now)
        return self._settle(client.receive(msg, now), now)

    def poll(self, now: float) -> Step:
        if self.done:
            return NOTHING
        if self.state is State.BACKOFF and self._wake is not None and now >= self._wake:
            self._wake = None
            event = Event.RETRY_HOLD if self.plan.hold_first and not self.held else Event.RETRY_WRITE
            return self._settle(self.fire(event, now), now)
        if self.state is State.CONFIRMING and self._check is not None:
            verdict = self._check.poll(now)
            if verdict is not None:
                return self._settle(self.fire(self.classify_verdict(verdict), now), now)
        return self._settle(self.client.poll(now), now)

    def cancel(self, now: float) -> Step:
        if self.done:
            return NOTHING
        return self._settle(self.fire(Event.CANCEL, now), now)

    # -- the table --
    def fire(self, event: Event, now: float) -> Step:
        entry = TRANSITIONS.get((self.state, event))  # type: ignore[arg-type]
        if entry is None:
            log.debug("upload cycle: %s ignored in %s", event, self.state)
            return NOTHING
        next_state, action = entry
        self._from, self.state = self.state, next_state
        return getattr(self, "_" + action)(now)  # type: ignore[no-any-return]

    def classify(self, done: TransferDone) -> Event | None:
        """The cycle event an inner operation's end is."""
        ok = done.result is MissionResult.ACCEPTED
        if self.state in (State.HOLDING, State.SECURING, State.RESUMING) and done.operation is Operation.COMMAND:
            return {State.HOLDING: (Event.HOLD_OK, Event.HOLD_REFUSED),
                    State.SECURING: (Event.SECURE_OK, Event.SECURE_REFUSED),
                    State.RESUMING: (Event.RESUME_OK, Event.RESUME_REFUSED)}[self.state][0 if ok else 1]
        if self.state is State.WRITING and done.operation is Operation.UPLOAD:
            self.upload = done.result
            if ok:
                return Event.WRITE_OK_CHECK if self.plan.confirm else Event.WRITE_OK
            return Event.WRITE_FAILED if self.writes < self.plan.attempts else Event.WRITE_FAILED_LAST
        if self.state is State.SETTING_CURRENT and done.operation is Operation.SET_CURRENT:
            if not ok:
                return Event.CURRENT_FAILED if self.current_tries < self.plan.current_attempts else Event.CURRENT_FAILED_LAST
            return self._current_ok()
        return None

    def classify_verdict(self, verdict: FlightVerdict) -> Event:
        """The cycle event the vehicle's verdict on the plan is."""
        self.verdict = verdict
        if verdict.verdict is Verdict.REFUSED:
            return Event.VERDICT_REFUSED
        if verdict.verdict is Verdict.UNCONFIRMED:
            self._note = "the vehicle gave no verdict on the plan (MISSION_CURRENT.mission_state said nothing)"
        if verdict.seq is not None and verdict.seq == self.plan.current_seq:
            self.current_s = verdict.decided_s
            return self._current_ok()
        return Event.VERDICT_FLOWN

    def _current_ok(self) -> Event:
        if not self.held:
            return Event.CURRENT_OK
        if self.mode is not None and self.mode != self.plan.autopilot.hold.custom_mode:
            return Event.CURRENT_OK_MODE_CHANGED
        return Event.CURRENT_OK_HELD

    # -- actions: each starts the next inner operation, or ends the cycle --
    def _hold(self, now: float) -> Step:
        return self.client.command(MAV_CMD_DO_SET_MODE, self.plan.autopilot.hold.set_mode_params, now)

    def _write_held(self, now: float) -> Step:
        self.held = True
        self._note = f"held in {self.plan.autopilot.hold.name} for the write"
        return self._write(now)

    def _write(self, now: float) -> Step:
        self.writes += 1
        self._watched_seq = self.seq if self.plan.watch_advance and not self.held else None
        return self.client.upload(self.plan.upload_items, now)

    def _abandon_and_hold(self, now: float) -> Step:
        log.warning("upload cycle: the vehicle moved on to item %s during the write: holding it", self.seq)
        self.writes -= 1              # not the write's fault: it starts again once the vehicle is held
        return self.client.cancel(now) + self._hold(now)

    def _back_off(self, now: float) -> Step:
        self._wake = now + self.plan.backoff_s * 2 ** (self.writes - 1)
        log.info("upload cycle: write %d failed (%s); again in %.1f s", self.writes, self.upload.name,
                 self._wake - now)
        return NOTHING

    def _confirm(self, now: float) -> Step:
        self.accepted_s = now
        c, p = self.client, self.plan
        state, total = self._reported or (0, 0)
        prior_refused = state == MISSION_STATE_NO_MISSION and p.autopilot.mission_total(total) not in (0, None)
        self._check = FlightCheck(c.target_system, c.target_component, len(p.items), now,
                                  settle_s=p.confirm_settle_s, timeout_s=p.confirm_timeout_s,
                                  prior_refused=prior_refused)
        return NOTHING

    def _set_current(self, now: float) -> Step:
        if self.accepted_s is None:
            self.accepted_s = now
        self.current_tries += 1
        return self.client.set_current(self.plan.current_seq, now, vehicle_seq=self.seq,
                                       command=self.plan.autopilot.set_current_command)

    def _refused(self, now: float) -> Step:
        assert self.verdict is not None
        self.upload = MissionResult.REFUSED
        return self._end(CycleResult.REFUSED, refusal=self.verdict.reason)

    def _resume(self, now: float) -> Step:
        self.current_s = now
        return self.client.command(MAV_CMD_DO_SET_MODE, self.plan.autopilot.auto.set_mode_params, now)

    def _secure(self, now: float) -> Step:
        if not self.plan.secure_on_failure or self.held:
            return self._failed(now)
        if self.accepted_s is not None and not self.plan.autopilot.writes_in_place:
            return self._failed(now)      # atomic: the vehicle flies the new plan already, safe
        return self._hold(now)

    def _accepted(self, now: float) -> Step:
        self.current_s = self.current_s or now
        return self._end(CycleResult.ACCEPTED)

    def _resumed(self, now: float) -> Step:
        self.held = False
        self._note = ", ".join(t for t in (self._note, f"back in {self.plan.autopilot.auto.name}") if t)
        return self._end(CycleResult.ACCEPTED)

    def _accepted_still_held(self, now: float) -> Step:
        self._note = f"{self.plan.autopilot.auto.name} refused: the vehicle stays in {self.plan.autopilot.hold.name}"
        return self._end(CycleResult.ACCEPTED)

    def _accepted_operator_mode(self, now: float) -> Step:
        self.held = False     # the operator took the vehicle over: not ours to resume
        self._note = "the operator changed mode: not resuming"
        return self._accepted(now)

    def _secured(self, now: float) -> Step:
        self.held = True
        return self._failed(now)

    def _failed(self, now: float) -> Step:
        if self.accepted_s is not None:
            return self._end(CycleResult.ACCEPTED_NOT_CURRENT)
        return self._end(CycleResult.HELD if self.held else CycleResult.FAILED)

    def _cancel(self, now: float) -> Step:
        step = self.client.cancel(now)
        if self._from is State.WRITING and self.plan.autopilot.writes_in_place and not self.held:
            # stopping mid-write: the storage is half written, and nobody will finish it. One hold
            # command, unacknowledged (the bridge is going), keeps the vehicle from flying into it.
            hold = self.plan.autopilot.hold
            step += Step((self.client.command_message(MAV_CMD_DO_SET_MODE, hold.set_mode_params),))
            self.held = True
            self._note = f"stopped mid-write: vehicle set to {hold.name}"
        return step + self._end(CycleResult.CANCELLED)

    def _end(self, result: CycleResult, refusal: str = "") -> Step:
        self.state = State.DONE
        self._wake = None
        return Step(events=(CycleDone(result, self.upload, self.writes, self.held, self.accepted_s,
                                      self.current_s, self._note, refusal),))

    # -- plumbing --
    def _settle(self, step: Step, now: float) -> Step:
        """Turn the inner operations' ends into cycle events (an action may end one at once)."""
        out = Step(step.send)
        pending = [e for e in step.events if isinstance(e, TransferDone)]
        other = [e for e in step.events if not isinstance(e, TransferDone)]
        out = out + Step(events=tuple(e for e in other if isinstance(e, CycleDone)))
        for _ in range(16):
            if not pending or self.done:
                break
            done = pending.pop(0)
            event = self.classify(done)
            if event is None:
                continue
            nxt = self.fire(event, now)
            out = out + Step(nxt.send, tuple(e for e in nxt.events if isinstance(e, CycleDone)))
            pending += [e for e in nxt.events if isinstance(e, TransferDone)]
        return out
