"""The sans-IO transfer machines, without sockets: the cases of MAVSDK's mission-transfer tests."""

from __future__ import annotations

import pytest

from lavlink.mavlink.dialect import load
from lavlink.mavlink.items import MissionItem, MissionType
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.transfer import (
    MissionClient,
    MissionServer,
    Operation,
    PlanAccepted,
    PlanCleared,
    Progress,
    Step,
    TransferConfig,
    TransferDone,
    UploadAborted,
)
from lavlink.testing import from_peer

mav = load()
GCS = (255, 190)
VEHICLE = (1, 1)
CFG = TransferConfig(timeout_s=1.0, item_timeout_s=0.2, retries=3)


def items(n: int, mission_type: MissionType = MissionType.MISSION) -> list[MissionItem]:
    return [MissionItem(i, 16, 470000000 + i * 1000, 80000000 + i, 100.0 + i, mission_type=mission_type) for i in range(n)]


def v(msg):  # a message as if sent by the vehicle
    return from_peer(msg, *VEHICLE)


def g(msg):  # a message as if sent by the GCS
    return from_peer(msg, *GCS)


def types(step: Step) -> list[str]:
    return [m.get_type() for m in step.send]


def done(step: Step) -> TransferDone:
    finished = [e for e in step.events if isinstance(e, TransferDone)]
    assert len(finished) == 1, step.events
    return finished[0]


def client() -> MissionClient:
    return MissionClient(*VEHICLE, config=CFG, mav=mav)


def request(seq: int, mission_type: int = 0, legacy: bool = False):
    cls = mav.MAVLink_mission_request_message if legacy else mav.MAVLink_mission_request_int_message
    return v(cls(GCS[0], GCS[1], seq, mission_type))


def ack(code: int, mission_type: int = 0):
    return v(mav.MAVLink_mission_ack_message(GCS[0], GCS[1], code, mission_type))


# --- client: upload ------------------------------------------------------------------------


def test_empty_upload_refused_up_front() -> None:
    c = client()
    step = c.upload([], 0.0)
    assert step.send == () and done(step).result is MissionResult.NO_ITEMS and not c.busy


@pytest.mark.parametrize("seqs", [[1, 2], [0, 2], [0, 0], [1, 0]])
def test_badly_sequenced_upload_refused_up_front(seqs: list[int]) -> None:
    c = client()
    step = c.upload([it.with_seq(s) for it, s in zip(items(len(seqs)), seqs)], 0.0)
    assert step.send == () and done(step).result is MissionResult.INVALID_SEQUENCE and not c.busy


def test_upload_happy_path_with_monotone_progress() -> None:
    c = client()
    plan = items(3)
    step = c.upload(plan, 0.0)
    assert types(step) == ["MISSION_COUNT"] and step.send[0].count == 3 and step.send[0].target_system == 1
    progress: list[int] = []
    for seq in range(3):
        step = c.receive(request(seq), 0.1)
        assert types(step) == ["MISSION_ITEM_INT"]
        assert MissionItem.from_message(step.send[0]) == plan[seq]
        progress += [e.done for e in step.events if isinstance(e, Progress)]
    step = c.receive(ack(0), 0.2)
    progress += [e.done for e in step.events if isinstance(e, Progress)]
    assert done(step).result is MissionResult.ACCEPTED and not c.busy
    assert progress == sorted(progress) and progress[-1] == 3


def test_count_resent_on_timeout_then_give_up() -> None:
    c = client()
    c.upload(items(2), 0.0)
    assert c.poll(0.5) == Step()  # not yet due
    resent = 0
    now = 0.0
    for _ in range(CFG.retries):
        now = c.deadline
        step = c.poll(now)
        assert types(step) == ["MISSION_COUNT"]
        resent += 1
    step = c.poll(c.deadline)
    assert done(step).result is MissionResult.TIMEOUT and resent == CFG.retries
    # the peer may have started the upload with a count whose requests we lost: tell it we stopped
    assert types(step) == ["MISSION_ACK"] and step.send[0].type == 15


def test_items_resent_on_repeated_requests_and_legacy_request_gets_item_int() -> None:
    c = client()
    c.upload(items(2), 0.0)
    first = c.receive(request(0), 0.1)
    again = c.receive(request(0), 0.2)
    legacy = c.receive(request(0, legacy=True), 0.3)
    assert types(first) == types(again) == types(legacy) == ["MISSION_ITEM_INT"]
    assert first.send[0].seq == again.send[0].seq == legacy.send[0].seq == 0


def test_item_resent_on_timeout_inside_transfer() -> None:
    c = client()
    c.upload(items(2), 0.0)
    c.receive(request(0), 0.0)
    step = c.poll(c.deadline)
    assert types(step) == ["MISSION_ITEM_INT"] and step.send[0].seq == 0


def test_ack_before_last_item_is_protocol_error() -> None:
    c = client()
    c.upload(items(3), 0.0)
    c.receive(request(0), 0.1)
    assert done(c.receive(ack(0), 0.2)).result is MissionResult.PROTOCOL_ERROR


def test_stale_accepted_before_any_request_is_ignored() -> None:
    """The previous upload's late ACK (answer to its repeated last item) must not end this one."""
    c = client()
    plan = items(2)
    c.upload(plan, 0.0)
    assert c.receive(ack(0), 0.05) == Step() and c.busy
    for seq in range(2):
        c.receive(request(seq), 0.1)
    assert done(c.receive(ack(0), 0.2)).result is MissionResult.ACCEPTED


def test_request_beyond_count_is_protocol_error() -> None:
    c = client()
    c.upload(items(2), 0.0)
    step = c.receive(request(5), 0.1)
    assert done(step).result is MissionResult.PROTOCOL_ERROR and types(step) == ["MISSION_ACK"]


@pytest.mark.parametrize("code", range(1, 16))
def test_every_nack_code_maps_to_its_result(code: int) -> None:
    c = client()
    c.upload(items(2), 0.0)
    c.receive(request(0), 0.1)
    result = done(c.receive(ack(code), 0.2)).result
    assert int(result) == code and mav.enums["MAV_MISSION_RESULT"][code].name == "MAV_MISSION_" + result.name


def test_stray_messages_outside_a_transfer_are_ignored() -> None:
    c = client()
    for msg in (request(0), ack(0), ack(3), v(mav.MAVLink_mission_count_message(255, 190, 4, 0)), v(mav.MAVLink_mission_current_message(2))):
        assert c.receive(msg, 0.0) == Step()
    assert c.poll(100.0) == Step() and not c.busy


def test_messages_from_other_systems_or_mission_types_are_ignored() -> None:
    c = client()
    c.upload(items(1), 0.0)
    other = from_peer(mav.MAVLink_mission_request_int_message(255, 190, 0, 0), 7, 1)
    assert c.receive(other, 0.1) == Step()
    assert c.receive(request(0, mission_type=1), 0.1) == Step()
    assert c.receive(ack(0, mission_type=1), 0.1) == Step() and c.busy


def test_cancel_sends_operation_cancelled() -> None:
    c = client()
    c.upload(items(2), 0.0)
    c.receive(request(0), 0.1)
    step = c.cancel(0.2)
    assert types(step) == ["MISSION_ACK"] and step.send[0].type == 15
    assert done(step).result is MissionResult.CANCELLED and not c.busy
    assert c.cancel(0.3) == Step()


def test_busy_client_refuses_a_second_operation() -> None:
    c = client()
    c.upload(items(2), 0.0)
    assert done(c.download(MissionType.MISSION, 0.1)).result is MissionResult.BUSY and c.busy


def test_items_give_up_after_retries_without_progress() -> None:
    c = client()
    c.upload(items(3), 0.0)
    c.receive(request(0), 0.0)
    sends = []
    for _ in range(CFG.retries + 1):
        sends.append(c.poll(c.deadline))
    assert done(sends[-1]).result is MissionResult.TIMEOUT
    assert types(sends[-1]) == ["MISSION_ACK"] and sends[-1].send[0].type == 15


# --- client: download, clear, set current ---------------------------------------------------


def test_download_with_out_of_order_and_duplicate_items() -> None:
    c = client()
    plan = items(3, MissionType.FENCE)
    step = c.download(MissionType.FENCE, 0.0)
    assert types(step) == ["MISSION_REQUEST_LIST"] and step.send[0].mission_type == 1
    step = c.receive(v(mav.MAVLink_mission_count_message(255, 190, 3, 1)), 0.1)
    assert types(step) == ["MISSION_REQUEST_INT"] and step.send[0].seq == 0
    step = c.receive(v(plan[1].to_message(mav, 255, 190)), 0.2)  # out of order
    assert types(step) == ["MISSION_REQUEST_INT"] and step.send[0].seq == 0
    c.receive(v(plan[0].to_message(mav, 255, 190)), 0.3)
    assert c.receive(v(plan[0].to_message(mav, 255, 190)), 0.3) == Step()  # duplicate
    c.receive(v(plan[1].to_message(mav, 255, 190)), 0.4)
    step = c.receive(v(plan[2].to_message(mav, 255, 190)), 0.5)
    assert types(step) == ["MISSION_ACK"] and step.send[0].type == 0 and step.send[0].mission_type == 1
    assert done(step).items == tuple(plan) and done(step).operation is Operation.DOWNLOAD


def test_download_of_empty_plan_and_request_list_resend() -> None:
    c = client()
    c.download(MissionType.MISSION, 0.0)
    assert types(c.poll(c.deadline)) == ["MISSION_REQUEST_LIST"]
    step = c.receive(v(mav.MAVLink_mission_count_message(255, 190, 0, 0)), 1.5)
    assert done(step).result is MissionResult.ACCEPTED and done(step).items == () and types(step) == ["MISSION_ACK"]


def test_download_nack() -> None:
    c = client()
    c.download(MissionType.MISSION, 0.0)
    assert done(c.receive(ack(3), 0.1)).result is MissionResult.UNSUPPORTED


def test_clear() -> None:
    c = client()
    assert types(c.clear(MissionType.FENCE, 0.0)) == ["MISSION_CLEAR_ALL"]
    assert c.receive(ack(0, mission_type=0), 0.1) == Step()  # the mission's ACK is not the fence's
    assert done(c.receive(ack(0, mission_type=1), 0.1)).result is MissionResult.ACCEPTED


def test_set_current_by_command() -> None:
    c = client()
    step = c.set_current(3, 0.0)
    assert types(step) == ["COMMAND_LONG"] and step.send[0].command == 224 and step.send[0].param1 == 3
    step = c.receive(v(mav.MAVLink_command_ack_message(224, 0)), 0.1)
    assert done(step).result is MissionResult.ACCEPTED


@pytest.mark.parametrize("how", ["denied", "unsupported", "silent"])
def test_set_current_falls_back_to_mission_set_current(how: str) -> None:
    c = client()
    c.set_current(2, 0.0)
    if how == "silent":
        step = c.poll(c.deadline)
        assert types(step) == ["COMMAND_LONG"] and step.send[0].confirmation == 1
        step = c.poll(c.deadline)
    else:
        step = c.receive(v(mav.MAVLink_command_ack_message(224, 2 if how == "denied" else 3)), 0.1)
    assert types(step) == ["MISSION_SET_CURRENT"] and step.send[0].seq == 2
    assert c.receive(v(mav.MAVLink_mission_current_message(1)), 0.2) == Step()
    assert done(c.receive(v(mav.MAVLink_mission_current_message(2)), 0.3)).result is MissionResult.ACCEPTED


# --- server ---------------------------------------------------------------------------------


def server(**kw) -> MissionServer:
    return MissionServer(config=CFG, mav=mav, **kw)


def upload_all(s: MissionServer, plan: list[MissionItem], now: float = 0.0) -> Step:
    mtype = int(plan[0].mission_type)
    step = s.receive(g(mav.MAVLink_mission_count_message(1, 1, len(plan), mtype)), now)
    for it in plan:
        step = s.receive(g(it.to_message(mav, 1, 1)), now)
    return step


def test_server_accepts_upload_and_keeps_old_plan_until_complete() -> None:
    s = server()
    old = items(2)
    step = upload_all(s, old)
    assert types(step) == ["MISSION_ACK"] and step.send[0].type == 0 and step.send[0].target_system == 255
    assert PlanAccepted(MissionType.MISSION, tuple(old), GCS) in step.events
    new = items(4)
    step = s.receive(g(mav.MAVLink_mission_count_message(1, 1, 4, 0)), 1.0)
    assert types(step) == ["MISSION_REQUEST_INT"] and step.send[0].seq == 0
    s.receive(g(new[0].to_message(mav, 1, 1)), 1.0)
    s.receive(g(new[1].to_message(mav, 1, 1)), 1.0)
    assert s.plan() == tuple(old) and s.uploading()
    # a download now serves the old plan
    step = s.receive(g(mav.MAVLink_mission_request_list_message(1, 1, 0)), 1.0)
    assert step.send[0].count == 2


def test_server_re_requests_expected_after_out_of_order_item_and_ignores_duplicates() -> None:
    s = server()
    plan = items(3)
    s.receive(g(mav.MAVLink_mission_count_message(1, 1, 3, 0)), 0.0)
    s.receive(g(plan[0].to_message(mav, 1, 1)), 0.0)
    step = s.receive(g(plan[2].to_message(mav, 1, 1)), 0.0)
    assert types(step) == ["MISSION_REQUEST_INT"] and step.send[0].seq == 1
    assert s.receive(g(plan[0].to_message(mav, 1, 1)), 0.0) == Step()
    s.receive(g(plan[1].to_message(mav, 1, 1)), 0.0)
    step = s.receive(g(plan[2].to_message(mav, 1, 1)), 0.0)
    assert s.plan() == tuple(plan) and any(isinstance(e, PlanAccepted) for e in step.events)


def test_server_answers_repeats_and_a_repeated_last_item_after_a_lost_ack() -> None:
    s = server()
    plan = items(2)
    upload_all(s, plan)
    step = s.receive(g(plan[1].to_message(mav, 1, 1)), 0.5)
    assert types(step) == ["MISSION_ACK"] and step.send[0].type == 0
    s.receive(g(mav.MAVLink_mission_request_list_message(1, 1, 0)), 1.0)
    one = s.receive(g(mav.MAVLink_mission_request_int_message(1, 1, 1, 0)), 1.0)
    two = s.receive(g(mav.MAVLink_mission_request_message(1, 1, 1, 0)), 1.0)
    assert types(one) == types(two) == ["MISSION_ITEM_INT"] and one.send[0].seq == two.send[0].seq == 1


def test_server_count_zero_clears_and_clear_all() -> None:
    s = server()
    upload_all(s, items(2))
    step = s.receive(g(mav.MAVLink_mission_count_message(1, 1, 0, 0)), 0.0)
    assert s.plan() == () and any(isinstance(e, PlanCleared) for e in step.events) and step.send[0].type == 0
    upload_all(s, items(2))
    step = s.receive(g(mav.MAVLink_mission_clear_all_message(1, 1, 0)), 0.0)
    assert s.plan() == () and step.send[0].type == 0


def test_server_keeps_mission_and_fence_apart() -> None:
    s = server()
    mission, fence = items(3), items(2, MissionType.FENCE)
    upload_all(s, mission)
    upload_all(s, fence)
    assert s.plan(MissionType.MISSION) == tuple(mission) and s.plan(MissionType.FENCE) == tuple(fence)
    s.receive(g(mav.MAVLink_mission_clear_all_message(1, 1, 1)), 0.0)
    assert s.plan(MissionType.MISSION) == tuple(mission) and s.plan(MissionType.FENCE) == ()
    # a fence item does not feed a mission upload
    s.receive(g(mav.MAVLink_mission_count_message(1, 1, 1, 0)), 0.0)
    s.receive(g(fence[0].to_message(mav, 1, 1)), 0.0)
    assert s.uploading(MissionType.MISSION) and s.plan() == tuple(mission)


def test_server_re_requests_on_timeout_then_gives_up_keeping_old_plan() -> None:
    s = server()
    old = items(1)
    upload_all(s, old)
    s.receive(g(mav.MAVLink_mission_count_message(1, 1, 2, 0)), 10.0)
    step = s.poll(s.deadline)
    assert types(step) == ["MISSION_REQUEST_INT"] and step.send[0].seq == 0
    now = 10.0
    for _ in range(200):
        if s.deadline is None:
            break
        now = s.deadline
        step = s.poll(now)
    assert s.deadline is None and s.plan() == tuple(old)
    assert any(isinstance(e, UploadAborted) and e.result is MissionResult.TIMEOUT for e in step.events)
    assert now - 10.0 >= CFG.timeout_s * (CFG.retries + 1) - 1e-9


def test_server_no_space_unsupported_and_validation() -> None:
    s = server(capacity=2, validate=lambda it: MissionResult.UNSUPPORTED_FRAME if it.frame == 1 else MissionResult.ACCEPTED)
    step = s.receive(g(mav.MAVLink_mission_count_message(1, 1, 3, 0)), 0.0)
    assert step.send[0].type == MissionResult.NO_SPACE
    step = s.receive(g(mav.MAVLink_mission_count_message(1, 1, 1, 2)), 0.0)  # rally: not served
    assert step.send[0].type == MissionResult.UNSUPPORTED and step.send[0].mission_type == 2
    s.receive(g(mav.MAVLink_mission_count_message(1, 1, 1, 0)), 0.0)
    bad = MissionItem(0, 16, frame=1)
    step = s.receive(g(bad.to_message(mav, 1, 1)), 0.0)
    assert step.send[0].type == MissionResult.UNSUPPORTED_FRAME and s.plan() == () and not s.uploading()


def test_server_ignores_stray_and_malformed_messages() -> None:
    s = server()
    for msg in (
        g(mav.MAVLink_mission_request_int_message(1, 1, 0, 0)),
        g(mav.MAVLink_mission_ack_message(1, 1, 0, 0)),
        g(items(1)[0].to_message(mav, 1, 1)),
        g(mav.MAVLink_mission_count_message(1, 1, 1, 9)),  # unknown mission type
        g(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)),
    ):
        assert s.receive(msg, 0.0) == Step()
    assert s.plan() == ()


def test_client_and_server_talk_to_each_other() -> None:
    """The two machines wired back to back, with every 3rd message dropped."""
    c, s = client(), server()
    plan = items(7)
    queue = [(m, "to_server") for m in c.upload(plan, 0.0).send]
    now, n, finished = 0.0, 0, None
    for _ in range(2000):
        if finished is not None:
            break
        if not queue:
            now = min(t for t in (c.deadline, s.deadline) if t is not None)
            queue += [(m, "to_server") for m in c.poll(now).send] + [(m, "to_client") for m in s.poll(now).send]
            continue
        msg, where = queue.pop(0)
        n += 1
        if n % 3 == 0:
            continue
        if where == "to_server":
            step = s.receive(g(msg), now)
            queue += [(m, "to_client") for m in step.send]
        else:
            step = c.receive(v(msg), now)
            queue += [(m, "to_server") for m in step.send]
            finished = next((e for e in step.events if isinstance(e, TransferDone)), None)
    assert finished is not None and finished.result is MissionResult.ACCEPTED
    assert s.plan() == tuple(plan)
