"""Every row of every transfer-client table, walked: each (state, event) leads where the table says.

For each work item a setup brings a fresh client into each state, and a trigger produces each event
(a message, an expired deadline, a cancel). The test checks that the trigger is classified as that
event, that the client ends in the row's next state, and what the row's action implies (an
operation that ends reports one TransferDone; "ignore" and "wait" send nothing; "resend" repeats
the last message).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from lavlink.mavlink.client import (
    ALL_WORK,
    ClearWork,
    CommandWork,
    DownloadWork,
    MissionClient,
    SetCurrentWork,
    UploadWork,
    Work,
)
from lavlink.mavlink.items import MissionType
from lavlink.mavlink.transfer import Step
from tests.mav_helpers import CFG, ack, client, command_ack, count, finished, item_msg, items, mission_current, request, types

PLAN = items(3)


def _fresh(kind: type[Work]) -> MissionClient:
    c = client()
    start: dict[type[Work], Callable[[], Step]] = {
        UploadWork: lambda: c.upload(PLAN, 0.0),
        DownloadWork: lambda: c.download(MissionType.MISSION, 0.0),
        ClearWork: lambda: c.clear(MissionType.MISSION, 0.0),
        CommandWork: lambda: c.command(176, (1, 12), 0.0),
        SetCurrentWork: lambda: c.set_current(2, 0.0),
    }
    start[kind]()
    return c


SETUPS: dict[tuple[type[Work], str], Callable[[MissionClient], Any]] = {
    (UploadWork, "COUNT_SENT"): lambda c: None,
    (UploadWork, "ITEMS"): lambda c: c.receive(request(0), 0.1),
    (DownloadWork, "LIST_SENT"): lambda c: None,
    (DownloadWork, "ITEMS"): lambda c: c.receive(count(3), 0.1),
    (ClearWork, "SENT"): lambda c: None,
    (CommandWork, "SENT"): lambda c: None,
    (SetCurrentWork, "SENT"): lambda c: None,
    (SetCurrentWork, "LEGACY_SENT"): lambda c: c.receive(command_ack(224, 3), 0.1),
}


def _poll(c: MissionClient) -> Step:
    assert c.deadline is not None
    return c.poll(c.deadline)


def _exhausted(c: MissionClient) -> Step:
    assert c.work is not None
    c.work.retries = CFG.retries
    return _poll(c)


def _after(*msgs: Any, then: Callable[[MissionClient], Step]) -> Callable[[MissionClient], Step]:
    def run(c: MissionClient) -> Step:
        for m in msgs:
            c.receive(m, 0.2)
        return then(c)
    return run


def _msg(m: Any) -> Callable[[MissionClient], Step]:
    return lambda c: c.receive(m, 0.3)


U, D, Cl, Co, Sc = UploadWork.Event, DownloadWork.Event, ClearWork.Event, CommandWork.Event, SetCurrentWork.Event
TRIGGERS: dict[Any, Callable[[MissionClient], Step]] = {
    U.REQUEST_FIRST: _msg(request(0)),
    U.REQUEST: _msg(request(1)),
    U.REQUEST_STALE: _msg(request(2)),
    U.REQUEST_BAD: _msg(request(7)),
    U.ACK_ACCEPTED: _after(request(1), request(2), then=_msg(ack(0))),
    U.ACK_STALE: _msg(ack(0)),
    U.ACK_EARLY: _msg(ack(0)),
    U.ACK_INVALID_SEQUENCE: _msg(ack(13)),
    U.ACK_CANCELLED: _msg(ack(15)),
    U.ACK_IDLE: _after(request(1), request(2), then=lambda c: (_poll(c), c.receive(ack(1), 0.3))[1]),
    U.ACK_REFUSED: _msg(ack(4)),
    U.ACK_BUSY: _msg(ack(1)),
    U.TIMEOUT: _poll,
    U.STALLED: lambda c: [_poll(c) for _ in range(3)][-1],
    U.TIMEOUT_AFTER_LAST: _after(request(1), request(2), then=_poll),
    U.TIMEOUT_AFTER_REPEAT: _after(request(1), request(2), then=lambda c: (_poll(c), _poll(c))[1]),
    U.GIVE_UP: _exhausted,
    U.CANCEL: lambda c: c.cancel(0.3),
    D.COUNT: _msg(count(3)),
    D.COUNT_EMPTY: _msg(count(0)),
    D.COUNT_AGAIN: _msg(count(3)),
    D.ITEM: _msg(item_msg(PLAN[0])),
    D.ITEM_LAST: _after(item_msg(PLAN[0]), item_msg(PLAN[1]), then=_msg(item_msg(PLAN[2]))),
    D.ITEM_DUPLICATE: _after(item_msg(PLAN[0]), then=_msg(item_msg(PLAN[0]))),
    D.ITEM_AHEAD: _msg(item_msg(PLAN[2])),
    D.ACK: _msg(ack(14)),
    D.TIMEOUT: _poll,
    D.GIVE_UP: _exhausted,
    D.CANCEL: lambda c: c.cancel(0.3),
    Cl.ACK: _msg(ack(0)),
    Cl.TIMEOUT: _poll,
    Cl.GIVE_UP: _exhausted,
    Cl.CANCEL: lambda c: c.cancel(0.3),
    Co.ACK_ACCEPTED: _msg(command_ack(176, 0)),
    Co.ACK_IN_PROGRESS: _msg(command_ack(176, 5)),
    Co.ACK_REFUSED: _msg(command_ack(176, 4)),
    Co.TIMEOUT: _poll,
    Co.GIVE_UP: _exhausted,
    Co.CANCEL: lambda c: c.cancel(0.3),
    Sc.ACK_ACCEPTED: _msg(command_ack(224, 0)),
    Sc.ACK_IN_PROGRESS: _msg(command_ack(224, 5)),
    Sc.ACK_REFUSED: _msg(command_ack(224, 2)),
    Sc.CURRENT_REACHED: _msg(mission_current(2)),
    Sc.TIMEOUT: _poll,
    Sc.FALLBACK: lambda c: (setattr(c.work, "retries", 1), _poll(c))[1],
    Sc.GIVE_UP: _exhausted,
    Sc.CANCEL: lambda c: c.cancel(0.3),
}

ROWS = [(kind, state, event, nxt, action) for kind in ALL_WORK
        for (state, event), (nxt, action) in kind.TRANSITIONS.items()]


@pytest.mark.parametrize("kind,state,event,nxt,action", ROWS,
                         ids=[f"{k.__name__}:{s.name}+{e.name}" for k, s, e, _, _ in ROWS])
def test_every_row(kind: type[Work], state: Any, event: Any, nxt: Any, action: str) -> None:
    c = _fresh(kind)
    SETUPS[(kind, state.name)](c)
    work = c.work
    assert work is not None and type(work) is kind and work.state is state
    seen: list[Any] = []
    fire = work.fire
    work.fire = lambda e, m, n: (seen.append(e), fire(e, m, n))[1]  # type: ignore[method-assign]
    before = list(work._last and [work._last.get_type()] or [])
    step = TRIGGERS[event](c)
    assert seen[-1] is event, f"the trigger was classified as {seen[-1]}, not {event}"
    if nxt is kind.State.DONE:
        assert len(finished(step)) == 1 and not c.busy
    else:
        assert not finished(step) and c.work is work and work.state is nxt
    if action in ("ignore", "wait"):
        assert step.send == ()
    if action == "resend":
        assert types(step) == before


@pytest.mark.parametrize("kind", ALL_WORK, ids=lambda k: k.__name__)
def test_every_live_state_handles_its_deadline_and_a_cancel(kind: type[Work]) -> None:
    """A deadline must always lead somewhere (else poll would be called again at once, for ever)."""
    table = kind.TRANSITIONS
    for state in kind.State:
        if state is kind.State.DONE:
            continue
        assert (state, kind.Event.CANCEL) in table
        assert (state, kind.Event.TIMEOUT) in table
        assert ((state, kind.Event.GIVE_UP) in table or (state, getattr(kind.Event, "FALLBACK", None)) in table)


@pytest.mark.parametrize("kind", ALL_WORK, ids=lambda k: k.__name__)
def test_every_action_exists_and_every_event_is_used(kind: type[Work]) -> None:
    actions = {action for _, action in kind.TRANSITIONS.values()}
    assert all(callable(getattr(kind, "_" + a, None)) for a in actions)
    assert {e for _, e in kind.TRANSITIONS} == set(kind.Event)
