"""The upload cycle without sockets: every row of its table, and its paths end to end (accepted,
accepted but not current, a NACK, a timeout, a cancel, a hold that a failure leaves behind)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from lavlink.bridge.cycle import TRANSITIONS, CycleDone, CyclePlan, CycleResult, Event, State, UploadCycle
from lavlink.mavlink.autopilot import ARDUPILOT, PLANE_AUTO, PLANE_LOITER, PX4
from lavlink.mavlink.client import MissionClient
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import Step, TransferConfig
from tests.mav_helpers import VEHICLE, ack, command_ack, items, mav, mission_current, request, v

QUICK = TransferConfig(timeout_s=0.5, item_timeout_s=0.1, retries=0)
PLAN_ITEMS = tuple(items(3))


def cycle(**plan: Any) -> UploadCycle:
    base = dict(items=PLAN_ITEMS, current_seq=1, autopilot=ARDUPILOT, attempts=2, backoff_s=0.5,
                current_attempts=2, secure_on_failure=True)
    base.update(plan)
    return UploadCycle(CyclePlan(**base), MissionClient(*VEHICLE, config=QUICK, mav=mav), vehicle_mode=PLANE_AUTO,
                       vehicle_seq=1)


def heartbeat(mode: int) -> Any:
    return v(mav.MAVLink_heartbeat_message(1, 3, 1, mode, 4, 3))


def ended(step: Step) -> CycleDone | None:
    return next((e for e in step.events if isinstance(e, CycleDone)), None)


# -- ways to finish the inner operation under way ------------------------------------------------------

def command_ok(c: UploadCycle, command: int = 176) -> Step:
    return c.receive(command_ack(command, 0), 0.2)


def command_refused(c: UploadCycle, command: int = 176) -> Step:
    return c.receive(command_ack(command, 4), 0.2)


def write_ok(c: UploadCycle) -> Step:
    for seq in range(len(PLAN_ITEMS)):
        c.receive(request(seq, legacy=True), 0.2)
    return c.receive(ack(0), 0.2)


def write_nack(c: UploadCycle) -> Step:
    return c.receive(ack(int(MissionResult.DENIED)), 0.2)


def set_current_ok(c: UploadCycle) -> Step:
    return c.receive(command_ack(224, 0), 0.2)


def set_current_fails(c: UploadCycle) -> Step:
    c.receive(command_ack(224, 2), 0.2)               # refused: the legacy message next ...
    step = Step()
    for _ in range(4):                                # ... which times out (retries = 0)
        if c.deadline is None or c.state is not State.SETTING_CURRENT:
            break
        step = c.poll(c.deadline)
        if c.state is not State.SETTING_CURRENT or c.current_tries > 1:
            break
    return step


def backoff_over(c: UploadCycle) -> Step:
    assert c.deadline is not None
    return c.poll(c.deadline)


# -- states, reached from a fresh cycle --------------------------------------------------------------

SETUPS: dict[State | tuple[State, Event], Callable[[], UploadCycle]] = {}


def _setup(state: State, key: State | tuple[State, Event] | None = None,
           **plan: Any) -> Callable[[Callable[[UploadCycle], Any]], None]:
    """Register how to bring a fresh cycle into ``state`` (for the rows of ``key``: one row, or
    every row of the state)."""
    def register(steps: Callable[[UploadCycle], Any]) -> None:
        def make() -> UploadCycle:
            c = cycle(**plan)
            c.start(0.0)
            steps(c)
            assert c.state is state, (state, c.state)
            return c
        SETUPS[key if key is not None else state] = make
    return register


_setup(State.HOLDING, hold_first=True)(lambda c: None)
_setup(State.WRITING, watch_advance=True)(lambda c: None)
_setup(State.SETTING_CURRENT)(write_ok)
_setup(State.CONFIRMING, autopilot=PX4)(write_ok)
_setup(State.WRITING, (State.WRITING, Event.WRITE_OK_CHECK), autopilot=PX4)(lambda c: None)
_setup(State.BACKOFF)(write_nack)
_setup(State.SECURING, attempts=1)(write_nack)


def _resuming() -> UploadCycle:
    c = cycle(resume=True)
    c.start(0.0)
    c.receive(heartbeat(PLANE_LOITER), 0.1)
    write_ok(c)
    set_current_ok(c)
    assert c.state is State.RESUMING
    return c


SETUPS[State.RESUMING] = _resuming


def px4_current(c: UploadCycle, seq: int, state: int, at: float = 1.0) -> Step:
    """PX4's MISSION_CURRENT about the plan of ``c`` (its item count), ``at`` seconds in."""
    return c.receive(v(mav.MAVLink_mission_current_message(seq, len(PLAN_ITEMS), state, 2)), at)


def held_in(c: UploadCycle, mode: int) -> None:
    c.held = True
    c.receive(heartbeat(mode), 0.2)


PX4_LOITER = PX4.hold.custom_mode
# in CONFIRMING the vehicle's verdict is the trigger: MISSION_CURRENT.mission_state after the settle
VERDICTS: dict[tuple[State, Event], Callable[[UploadCycle], Step]] = {
    (State.CONFIRMING, Event.VERDICT_FLOWN): lambda c: px4_current(c, 2, 2),
    (State.CONFIRMING, Event.VERDICT_REFUSED): lambda c: px4_current(c, 0, 1),
    (State.CONFIRMING, Event.CURRENT_OK): lambda c: px4_current(c, 1, 2),
    (State.CONFIRMING, Event.CURRENT_OK_HELD): lambda c: (held_in(c, PX4_LOITER), px4_current(c, 1, 2))[1],
    (State.CONFIRMING, Event.CURRENT_OK_MODE_CHANGED): lambda c: (held_in(c, PX4.auto.custom_mode),
                                                                  px4_current(c, 1, 2))[1],
}

TRIGGERS: dict[Event, Callable[[UploadCycle], Step]] = {
    Event.HOLD_OK: command_ok,
    Event.HOLD_REFUSED: command_refused,
    Event.WRITE_OK: write_ok,
    Event.WRITE_OK_CHECK: write_ok,
    Event.WRITE_FAILED: write_nack,
    Event.WRITE_FAILED_LAST: lambda c: (setattr(c, "writes", c.plan.attempts), write_nack(c))[1],
    Event.ADVANCED: lambda c: c.receive(mission_current(2), 0.2),
    Event.CURRENT_OK: set_current_ok,
    Event.CURRENT_OK_HELD: lambda c: (setattr(c, "held", True), c.receive(heartbeat(PLANE_LOITER), 0.2),
                                      set_current_ok(c))[2],
    Event.CURRENT_OK_MODE_CHANGED: lambda c: (setattr(c, "held", True), c.receive(heartbeat(PLANE_AUTO), 0.2),
                                              set_current_ok(c))[2],
    Event.CURRENT_FAILED: set_current_fails,
    Event.CURRENT_FAILED_LAST: lambda c: (setattr(c, "current_tries", c.plan.current_attempts), set_current_fails(c))[1],
    Event.RESUME_OK: lambda c: command_ok(c),
    Event.RESUME_REFUSED: lambda c: command_refused(c),
    Event.RETRY_HOLD: lambda c: (setattr(c, "plan", CyclePlan(**{**c.plan.__dict__, "hold_first": True})),
                                 backoff_over(c))[1],
    Event.RETRY_WRITE: backoff_over,
    Event.SECURE_OK: command_ok,
    Event.SECURE_REFUSED: command_refused,
    Event.CANCEL: lambda c: c.cancel(0.3),
}

ROWS = [(state, event, nxt, action) for (state, event), (nxt, action) in TRANSITIONS.items()]


@pytest.mark.parametrize("state,event,nxt,action", ROWS, ids=[f"{s.name}+{e.name}" for s, e, _, _ in ROWS])
def test_every_row(state: State, event: Event, nxt: State, action: str) -> None:
    c = SETUPS.get((state, event), SETUPS[state])()
    seen: list[Event] = []
    fire = c.fire
    c.fire = lambda e, now: (seen.append(e), fire(e, now))[1]  # type: ignore[method-assign]
    step = VERDICTS.get((state, event), TRIGGERS.get(event))(c)  # type: ignore[misc]
    assert event in seen, f"the trigger fired {seen}, not {event}"
    assert seen[0] is event
    if nxt is State.DONE:
        assert c.done and ended(step) is not None
    else:
        assert c.state is nxt and ended(step) is None


def test_every_live_state_can_be_cancelled_and_every_action_exists() -> None:
    for state in State:
        if state is not State.DONE:
            assert (state, Event.CANCEL) in TRANSITIONS
    assert all(callable(getattr(UploadCycle, "_" + a, None)) for _, a in TRANSITIONS.values())
    assert {e for _, e in TRANSITIONS} == set(Event)


# -- whole paths -------------------------------------------------------------------------------------

def test_accepted_path_sends_the_count_then_set_current() -> None:
    c = cycle()
    first = c.start(0.0)
    assert [m.get_type() for m in first.send] == ["MISSION_COUNT"]
    write_ok(c)
    done = ended(set_current_ok(c))
    assert done is not None and done.result is CycleResult.ACCEPTED and not done.held
    assert done.accepted_s is not None and done.current_s is not None and done.attempts == 1


def test_hold_first_then_write_then_resume() -> None:
    c = cycle(hold_first=True)
    first = c.start(0.0)
    assert [m.get_type() for m in first.send] == ["COMMAND_LONG"] and first.send[0].param2 == PLANE_LOITER
    command_ok(c)
    assert c.held and c.state is State.WRITING
    write_ok(c)
    c.receive(heartbeat(PLANE_LOITER), 0.2)
    step = set_current_ok(c)
    assert c.state is State.RESUMING and step.send[0].command == 176 and step.send[0].param2 == PLANE_AUTO
    done = ended(command_ok(c))
    assert done is not None and done.result is CycleResult.ACCEPTED and not done.held


def test_a_nack_is_retried_after_a_backoff_then_the_vehicle_is_secured() -> None:
    c = cycle(attempts=2)
    c.start(0.0)
    write_nack(c)
    assert c.state is State.BACKOFF and c.deadline == pytest.approx(0.2 + 0.5)
    assert c.poll(0.3) == Step()                                    # not yet
    retry = backoff_over(c)
    assert [m.get_type() for m in retry.send] == ["MISSION_COUNT"]
    secure = write_nack(c)                                          # the last attempt: no backoff
    assert c.state is State.SECURING and secure.send[0].command == 176 and secure.send[0].param2 == PLANE_LOITER
    done = ended(command_ok(c))
    assert done is not None and done.result is CycleResult.HELD and done.held
    assert done.upload is MissionResult.DENIED and done.attempts == 2


def test_a_timeout_without_need_to_secure_ends_failed() -> None:
    c = cycle(attempts=1, secure_on_failure=False)
    c.start(0.0)
    step = Step()
    for _ in range(5):
        step = c.poll(c.deadline) if c.deadline is not None else step
        if c.done:
            break
    done = ended(step)
    assert done is not None and done.result is CycleResult.FAILED and done.upload is MissionResult.TIMEOUT


def test_accepted_but_not_current_holds_the_vehicle_and_says_so() -> None:
    c = cycle(current_attempts=1)
    c.start(0.0)
    write_ok(c)
    set_current_fails(c)
    assert c.state is State.SECURING
    done = ended(command_ok(c))
    assert done is not None and done.result is CycleResult.ACCEPTED_NOT_CURRENT and done.held
    assert done.accepted_s is not None and done.current_s is None


def test_the_vehicle_moving_on_during_an_unheld_write_is_held_and_the_write_begun_again() -> None:
    c = cycle(watch_advance=True)
    c.start(0.0)
    c.receive(request(0, legacy=True), 0.1)
    step = c.receive(mission_current(2), 0.15)                      # it finished item 1 meanwhile
    kinds = [m.get_type() for m in step.send]
    assert kinds == ["MISSION_ACK", "COMMAND_LONG"] and step.send[0].type == 15 and step.send[1].param2 == PLANE_LOITER
    assert c.state is State.HOLDING
    command_ok(c)
    assert c.state is State.WRITING and c.held and c.writes == 1


def test_an_operator_mode_change_while_held_is_respected() -> None:
    c = cycle(resume=True)
    c.start(0.0)
    write_ok(c)
    c.receive(heartbeat(PLANE_AUTO + 1), 0.2)                     # RTL, chosen by the operator
    done = ended(set_current_ok(c))
    assert done is not None and done.result is CycleResult.ACCEPTED and not done.held
    assert "operator" in done.note


def test_cancel_ends_the_cycle_and_a_half_written_mission_is_not_flown() -> None:
    """Cancelled mid-write (the bridge stopping) on ArduPilot: the vehicle is told the upload ended
    and is set to LOITER with one command, since the storage is now half written."""
    c = cycle()
    c.start(0.0)
    c.receive(request(0, legacy=True), 0.1)
    step = c.cancel(0.2)
    done = ended(step)
    assert done is not None and done.result is CycleResult.CANCELLED and done.held and "LOITER" in done.note
    assert [m.get_type() for m in step.send] == ["MISSION_ACK", "COMMAND_LONG"]
    assert step.send[0].type == 15 and step.send[1].param2 == PLANE_LOITER
    assert c.cancel(0.3) == Step() and c.receive(ack(0), 0.3) == Step()


def test_cancel_while_setting_current_sends_no_hold() -> None:
    c = cycle()
    c.start(0.0)
    write_ok(c)
    step = c.cancel(0.3)
    assert [m.get_type() for m in step.send] == [] and not ended(step).held  # type: ignore[union-attr]


# -- PX4: its navigator's verdict after ACCEPTED -------------------------------------------------------

def px4_event(name: str) -> Any:
    """An EVENT frame of PX4's, as the link hands it over (pymavlink: MAVLink_unknown)."""
    from lavlink.mavlink.px4_wire import EventMessage, Px4Event, event_id

    enc = mav.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
    frame = EventMessage(Px4Event(event_id(name), 1000, 1, 0, 0, 0x33, b"")).pack(enc)
    return mav.MAVLink(None, 255, 190).parse_buffer(frame)[0]


def test_px4_uploads_flag_the_item_to_continue_from_and_a_verdict_there_needs_no_set_current() -> None:
    c = cycle(autopilot=PX4, current_seq=1)
    c.start(0.0)
    c.receive(request(0, legacy=True), 0.1)
    sent = c.receive(request(1, legacy=True), 0.1).send[0]
    assert sent.seq == 1 and sent.current == 1
    c.receive(request(2, legacy=True), 0.1)
    assert ended(c.receive(ack(0), 0.2)) is None and c.state is State.CONFIRMING
    assert ended(px4_current(c, 1, 2, at=0.3)) is None          # within the settle: may be the old mission's
    done = ended(px4_current(c, 1, 2, at=0.8))                  # NOT_STARTED, at the item asked for
    assert done is not None and done.result is CycleResult.ACCEPTED and done.upload is MissionResult.ACCEPTED


def test_px4_sets_another_current_item_with_mission_set_current_alone() -> None:
    c = cycle(autopilot=PX4, current_seq=1)
    c.start(0.0)
    write_ok(c)
    step = px4_current(c, 2, 3, at=1.0)                         # ACTIVE, but flying item 2
    assert c.state is State.SETTING_CURRENT and [m.get_type() for m in step.send] == ["MISSION_SET_CURRENT"]
    done = ended(c.receive(mission_current(1), 1.2))
    assert done is not None and done.result is CycleResult.ACCEPTED


def test_px4_refusing_the_plan_after_accepted_ends_the_cycle_refused_with_its_reason() -> None:
    c = cycle(autopilot=PX4)
    c.start(0.0)
    write_ok(c)
    c.receive(px4_event("navigator_mis_land_missing"), 0.3)
    done = ended(px4_current(c, 0, 1, at=1.0))                   # NO_MISSION although it holds 3 items
    assert done is not None and done.result is CycleResult.REFUSED and done.upload is MissionResult.REFUSED
    assert done.refusal == "Mission rejected: Landing waypoint/pattern required" and not done.held


def test_px4_refusal_heard_as_statustext_alone() -> None:
    c = cycle(autopilot=PX4)
    c.start(0.0)
    write_ok(c)
    c.receive(v(mav.MAVLink_statustext_message(2, b"Mission rejected: starts with landing.\t")), 0.3)
    done = ended(px4_current(c, 0, 1, at=0.9))
    assert done is not None and done.refusal == "Mission rejected: starts with landing"


def test_px4_without_mission_state_is_unconfirmed_then_set_current() -> None:
    c = cycle(autopilot=PX4)
    c.start(0.0)
    write_ok(c)
    c.receive(mission_current(0), 1.0)                           # no state reported: not a verdict
    step = c.poll(0.2 + c.plan.confirm_timeout_s)
    assert c.state is State.SETTING_CURRENT and [m.get_type() for m in step.send] == ["MISSION_SET_CURRENT"]


def test_px4_set_current_failing_ends_accepted_not_current_without_holding() -> None:
    """An atomic autopilot already flies the new plan: holding it (and retrying every 2 s, the
    replan storm first seen on PX4) would help nothing."""
    c = cycle(autopilot=PX4, current_seq=1, current_attempts=1)
    c.start(0.0)
    write_ok(c)
    px4_current(c, 2, 3, at=1.0)
    step = Step()
    for _ in range(10):
        if c.done or c.deadline is None:
            break
        step = c.poll(c.deadline)
    done = ended(step)
    assert done is not None and done.result is CycleResult.ACCEPTED_NOT_CURRENT and not done.held
    assert not any(m.get_type() == "COMMAND_LONG" for m in step.send)


def test_px4_no_mission_at_a_later_item_after_an_earlier_refusal_is_unconfirmed_not_refused() -> None:
    """PX4 keeps reporting its earlier NO_MISSION for a valid mission flown from an item other than
    0 outside AUTO.MISSION: without a refusal EVENT that proves nothing."""
    c = cycle(autopilot=PX4, current_seq=1)
    c.start(0.0)
    c.receive(v(mav.MAVLink_mission_current_message(0, 5, 1, 2)), 0.05)     # the earlier plan: refused
    write_ok(c)
    step = px4_current(c, 1, 1, at=1.0)
    assert c.verdict is not None and c.verdict.verdict.name == "UNCONFIRMED"
    done = ended(step)
    assert done is not None and done.result is CycleResult.ACCEPTED and "no verdict" in done.note
