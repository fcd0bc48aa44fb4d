"""The transfer client without sockets, in whole exchanges: the cases MAVSDK's client survives, and
what real autopilots do to it (ArduPilot's INVALID_SEQUENCE, its re-requests, a lost final ACK)."""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import pytest

from lavlink.mavlink.client import MissionClient, UploadWork
from lavlink.mavlink.items import MissionItem, MissionType
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.server import ARDUPILOT, IDEAL, PX4, MissionServer, ServerBehaviour
from lavlink.mavlink.transfer import Operation, Step, TransferDone, TransferProgress
from lavlink.testing.plugin import from_peer
from tests.mav_helpers import (
    CFG,
    ack,
    client,
    command_ack,
    count,
    done,
    finished,
    g,
    item_msg,
    items,
    mav,
    mission_current,
    request,
    types,
    v,
)


# --- upload ---------------------------------------------------------------------------------------------

def test_empty_upload_refused_up_front() -> None:
    c = client()
    step = c.upload([], 0.0)
    assert step.send == () and done(step).result is MissionResult.NO_ITEMS and not c.busy


@pytest.mark.parametrize("seqs", [[1, 2], [0, 2], [0, 0], [1, 0]])
def test_badly_sequenced_upload_refused_up_front(seqs: list[int]) -> None:
    c = client()
    step = c.upload([it.with_seq(s) for it, s in zip(items(len(seqs)), seqs)], 0.0)
    assert step.send == () and done(step).result is MissionResult.INVALID_SEQUENCE and not c.busy


@pytest.mark.parametrize("bad", [
    MissionItem(1, 16, 4_743_437_900_000_000, 85000000, 100.0),   # degrees ×1e7 taken for degrees: not an int32
    MissionItem(1, 16, 950_000_000, 85000000, 100.0),             # 95° of latitude
    MissionItem(1, 16, 470000000, 1_900_000_000, 100.0),           # 190° of longitude
    MissionItem(1, 16, 470000000, 85000000, math.nan),
    MissionItem(1, 16, 470000000, 85000000, 100.0, param2=math.inf),
    MissionItem(1, 16, 470000000, 85000000, 90000.0),              # 90 km: beyond what ArduPilot stores
], ids=["int32", "lat", "lon", "nan-alt", "inf-param", "alt"])
def test_unsendable_items_are_refused_before_the_count(bad: MissionItem) -> None:
    step = client().upload([items(1)[0], bad], 0.0)
    assert step.send == () and done(step).result is MissionResult.INVALID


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
        progress += [e.done for e in step.events if isinstance(e, TransferProgress)]
    step = c.receive(ack(0), 0.2)
    progress += [e.done for e in step.events if isinstance(e, TransferProgress)]
    assert done(step).result is MissionResult.ACCEPTED and not c.busy
    assert progress == sorted(progress) and progress[-1] == 3


def test_count_resent_on_timeout_then_give_up() -> None:
    c = client()
    c.upload(items(2), 0.0)
    assert c.poll(0.5) == Step()  # not yet due
    for _ in range(CFG.retries):
        assert types(c.poll(c.deadline)) == ["MISSION_COUNT"]
    step = c.poll(c.deadline)
    assert done(step).result is MissionResult.TIMEOUT
    # the vehicle may have started the upload with a count whose requests we lost: tell it we stopped
    assert types(step) == ["MISSION_ACK"] and step.send[0].type == 15


def test_repeated_and_legacy_requests_are_answered_with_item_int() -> None:
    c = client()
    c.upload(items(2), 0.0)
    first = c.receive(request(0), 0.1)
    again = c.receive(request(0), 0.2)
    legacy = c.receive(request(0, legacy=True), 0.3)
    assert types(first) == types(again) == types(legacy) == ["MISSION_ITEM_INT"]
    assert first.send[0].seq == again.send[0].seq == legacy.send[0].seq == 0


def test_no_item_is_resent_unasked_and_a_stalled_upload_starts_over() -> None:
    """The vehicle drives an upload: a silence is waited out, never raced with an item it did not
    ask for (ArduPilot would NACK it with INVALID_SEQUENCE); the vehicle's re-request is answered.
    Three silences in a row: the vehicle stopped asking, and the count restarts the upload."""
    c = client(replace(CFG, retries=5))
    c.upload(items(3), 0.0)
    c.receive(request(0), 0.0)
    assert c.poll(c.deadline).send == ()
    assert c.receive(request(0), 1.1).send[0].seq == 0     # the vehicle's own re-request
    assert c.poll(c.deadline).send == () and c.poll(c.deadline).send == ()
    assert types(c.poll(c.deadline)) == ["MISSION_COUNT"]
    for seq in range(3):
        assert c.receive(request(seq), 5.0).send[0].seq == seq
    assert done(c.receive(ack(0), 5.1)).result is MissionResult.ACCEPTED


def test_invalid_sequence_is_not_final() -> None:
    """ArduPilot NACKs an item it did not expect (a duplicate of ours) and keeps the transfer open."""
    c = client()
    c.upload(items(3), 0.0)
    c.receive(request(0), 0.0)
    c.receive(request(1), 0.1)
    assert c.receive(ack(13), 0.2) == Step() and c.busy
    c.receive(request(1), 1.1)                               # ArduPilot re-requests after 1 s
    c.receive(request(2), 1.2)
    assert done(c.receive(ack(0), 1.3)).result is MissionResult.ACCEPTED


def last_item_sent() -> MissionClient:
    """A client whose two-item upload has sent its last item (and waits for the final ACK)."""
    c = client()
    c.upload(items(2), 0.0)
    c.receive(request(0), 0.0)
    c.receive(request(1), 0.1)
    return c


def test_lost_final_ack_repeats_the_last_item_then_resends_the_count() -> None:
    c = last_item_sent()                                     # ... and its ACK is lost
    step = c.poll(c.deadline)
    assert types(step) == ["MISSION_ITEM_INT"] and step.send[0].seq == 1   # PX4 would ACK this
    step = c.poll(c.deadline)
    assert types(step) == ["MISSION_COUNT"]                  # a second silence: the repeat was lost too
    c.receive(request(0), 1.2)
    c.receive(request(1), 1.3)
    assert done(c.receive(ack(0), 1.4)).result is MissionResult.ACCEPTED


def test_an_idle_ardupilots_error_to_the_repeated_last_item_restarts_the_upload_at_once() -> None:
    """Not a verdict on the upload (it completed and its ACK was lost, or its NACK was lost): the
    count goes out again without waiting, and the upload ends ACCEPTED."""
    c = last_item_sent()
    assert types(c.poll(c.deadline)) == ["MISSION_ITEM_INT"]                # the final ACK was lost
    step = c.receive(ack(1), 1.7)                                            # ERROR: "not receiving"
    assert types(step) == ["MISSION_COUNT"] and c.busy
    c.receive(request(0), 1.8)
    c.receive(request(1), 1.9)
    assert done(c.receive(ack(0), 2.0)).result is MissionResult.ACCEPTED


def test_error_to_the_last_item_sent_once_is_final() -> None:
    c = last_item_sent()
    assert done(c.receive(ack(1), 0.2)).result is MissionResult.ERROR


def test_a_lost_final_ack_on_ardupilot_ends_accepted() -> None:
    """Back to back with the ArduPilot profile, the first final ACK dropped."""
    dropped: list[Any] = []

    def drop_first_final_ack(msg: Any, where: str) -> bool:
        if where == "to_client" and msg.get_type() == "MISSION_ACK" and msg.type == MissionResult.ACCEPTED \
                and not dropped:
            dropped.append(msg)
            return True
        return False

    end, s = back_to_back(ARDUPILOT, items(3), drop_first_final_ack)
    assert dropped and end is not None and end.result is MissionResult.ACCEPTED
    assert s.plan() == tuple(ARDUPILOT.store(it) for it in items(3)) and s.complete()


def test_ack_before_last_item_is_protocol_error() -> None:
    c = client()
    c.upload(items(3), 0.0)
    c.receive(request(0), 0.1)
    assert done(c.receive(ack(0), 0.2)).result is MissionResult.PROTOCOL_ERROR


def test_stale_accepted_before_any_request_is_ignored() -> None:
    """The previous upload's late ACK must not end this one."""
    c = client()
    c.upload(items(2), 0.0)
    assert c.receive(ack(0), 0.05) == Step() and c.busy
    for seq in range(2):
        c.receive(request(seq), 0.1)
    assert done(c.receive(ack(0), 0.2)).result is MissionResult.ACCEPTED


def test_request_beyond_count_is_protocol_error() -> None:
    c = client()
    c.upload(items(2), 0.0)
    c.receive(request(0), 0.1)
    step = c.receive(request(5), 0.1)
    assert done(step).result is MissionResult.PROTOCOL_ERROR and types(step) == ["MISSION_ACK"]


@pytest.mark.parametrize("code", [c for c in range(1, 16) if c != 13])
def test_every_final_nack_code_maps_to_its_result(code: int) -> None:
    c = client()
    c.upload(items(2), 0.0)
    c.receive(request(0), 0.1)
    result = done(c.receive(ack(code), 0.2)).result
    assert int(result) == code and mav.enums["MAV_MISSION_RESULT"][code].name == "MAV_MISSION_" + result.name


def test_stray_messages_outside_a_transfer_are_ignored() -> None:
    c = client()
    for msg in (request(0), ack(0), ack(3), count(4), mission_current(2)):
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
    steps = [c.poll(c.deadline) for _ in range(CFG.retries + 1)]
    assert [types(s) for s in steps[:-1]] == [[], [], ["MISSION_COUNT"]]      # wait, wait, start over
    assert done(steps[-1]).result is MissionResult.TIMEOUT
    assert types(steps[-1]) == ["MISSION_ACK"] and steps[-1].send[0].type == 15


# --- download, clear, set current, commands --------------------------------------------------------------

def test_download_with_out_of_order_and_duplicate_items() -> None:
    c = client()
    plan = items(3, MissionType.FENCE)
    step = c.download(MissionType.FENCE, 0.0)
    assert types(step) == ["MISSION_REQUEST_LIST"] and step.send[0].mission_type == 1
    step = c.receive(count(3, 1), 0.1)
    assert types(step) == ["MISSION_REQUEST_INT"] and step.send[0].seq == 0
    step = c.receive(item_msg(plan[1]), 0.2)  # out of order
    assert types(step) == ["MISSION_REQUEST_INT"] and step.send[0].seq == 0
    c.receive(item_msg(plan[0]), 0.3)
    assert c.receive(item_msg(plan[0]), 0.3) == Step()  # duplicate
    c.receive(item_msg(plan[1]), 0.4)
    step = c.receive(item_msg(plan[2]), 0.5)
    assert types(step) == ["MISSION_ACK"] and step.send[0].type == 0 and step.send[0].mission_type == 1
    assert done(step).items == tuple(plan) and done(step).operation is Operation.DOWNLOAD


def test_download_keeps_the_frame_code_the_vehicle_reports() -> None:
    c = client()
    c.download(MissionType.MISSION, 0.0)
    c.receive(count(1), 0.1)
    msg = items(1)[0].to_message(mav, 255, 190)
    msg.frame = 3          # ArduPilot: GLOBAL_RELATIVE_ALT inside MISSION_ITEM_INT, x/y still degE7
    got = done(c.receive(v(msg), 0.2)).items[0]
    assert got.frame == 3 and got.lat_e7 == items(1)[0].lat_e7


def test_download_of_empty_plan_and_request_list_resend() -> None:
    c = client()
    c.download(MissionType.MISSION, 0.0)
    assert types(c.poll(c.deadline)) == ["MISSION_REQUEST_LIST"]
    step = c.receive(count(0), 1.5)
    assert done(step).result is MissionResult.ACCEPTED and done(step).items == () and types(step) == ["MISSION_ACK"]


def test_download_denied_while_the_vehicle_receives() -> None:
    c = client()
    c.download(MissionType.MISSION, 0.0)
    assert done(c.receive(ack(14), 0.1)).result is MissionResult.DENIED


def test_clear() -> None:
    c = client()
    assert types(c.clear(MissionType.FENCE, 0.0)) == ["MISSION_CLEAR_ALL"]
    assert c.receive(ack(0, mission_type=0), 0.1) == Step()  # the mission's ACK is not the fence's
    assert done(c.receive(ack(0, mission_type=1), 0.1)).result is MissionResult.ACCEPTED


def test_set_current_by_command() -> None:
    c = client()
    step = c.set_current(3, 0.0)
    assert types(step) == ["COMMAND_LONG"] and step.send[0].command == 224 and step.send[0].param1 == 3
    assert done(c.receive(command_ack(224, 0), 0.1)).result is MissionResult.ACCEPTED


@pytest.mark.parametrize("how", ["denied", "unsupported", "silent"])
def test_set_current_falls_back_to_mission_set_current(how: str) -> None:
    c = client()
    c.set_current(2, 0.0)
    if how == "silent":
        step = c.poll(c.deadline)
        assert types(step) == ["COMMAND_LONG"] and step.send[0].confirmation == 1
        step = c.poll(c.deadline)
    else:
        step = c.receive(command_ack(224, 2 if how == "denied" else 3), 0.1)
    assert types(step) == ["MISSION_SET_CURRENT"] and step.send[0].seq == 2
    assert c.receive(mission_current(1), 0.2) == Step()
    assert done(c.receive(mission_current(2), 0.3)).result is MissionResult.ACCEPTED


@pytest.mark.parametrize("code,result", [(0, MissionResult.ACCEPTED), (2, MissionResult.DENIED),
                                         (3, MissionResult.UNSUPPORTED), (4, MissionResult.ERROR)])
def test_command_results(code: int, result: MissionResult) -> None:
    c = client()
    step = c.command(176, (1, 12), 0.0)
    assert types(step) == ["COMMAND_LONG"] and step.send[0].param2 == 12 and step.send[0].param7 == 0
    assert c.receive(command_ack(224, 0), 0.1) == Step()       # another command's ACK
    assert c.receive(command_ack(176, 5), 0.1) == Step()       # in progress
    assert done(c.receive(command_ack(176, code), 0.2)).result is result


# --- client and server, back to back -------------------------------------------------------------------

def back_to_back(behaviour: ServerBehaviour, plan: list[MissionItem], drop: Callable[[Any, str], bool],
                 server: MissionServer | None = None) -> tuple[TransferDone | None, MissionServer]:
    """Upload ``plan`` from the client to a server of ``behaviour`` (or ``server``) on one clock,
    through a link that loses what ``drop(msg, "to_server" | "to_client")`` says; the upload's end
    and the server."""
    c = client()
    s = server if server is not None else MissionServer(behaviour=behaviour, config=CFG, mav=mav)
    queue = [(m, "to_server") for m in c.upload(plan, 0.0).send]
    now, end = 0.0, None
    for _ in range(5000):
        if end is not None:
            break
        if not queue:
            now = min(t for t in (c.deadline, s.deadline) if t is not None)
            queue += [(m, "to_server") for m in c.poll(now).send] + [(m, "to_client") for m in s.poll(now).send]
            continue
        msg, where = queue.pop(0)
        if drop(msg, where):
            continue
        if where == "to_server":
            queue += [(m, "to_client") for m in s.receive(g(msg), now).send]
        else:
            step = c.receive(v(msg), now)
            queue += [(m, "to_server") for m in step.send]
            end = next(iter(finished(step)), None)
    return end, s


@pytest.mark.parametrize("behaviour", [IDEAL, PX4, ARDUPILOT], ids=lambda b: b.name)
@pytest.mark.parametrize("loss,seed", [(0.0, 0)] + [(0.25, s) for s in range(5)])
def test_client_and_server_talk_to_each_other(behaviour, loss: float, seed: int) -> None:
    """The two machines wired together through a link that loses a seeded quarter of the messages
    each way, on one clock: the upload ends ACCEPTED and the server holds exactly the plan."""
    rng = random.Random(seed)
    plan = items(7)
    end, s = back_to_back(behaviour, plan, lambda msg, where: rng.random() < loss)
    assert end is not None and end.result is MissionResult.ACCEPTED
    assert s.plan() == tuple(behaviour.store(it) for it in plan) and s.complete()


def test_upload_work_table_reads_as_the_docs_describe() -> None:
    S, E = UploadWork.State, UploadWork.Event
    t = UploadWork.TRANSITIONS
    assert t[(S.COUNT_SENT, E.REQUEST_FIRST)][0] is S.ITEMS
    assert t[(S.ITEMS, E.ACK_ACCEPTED)][0] is S.DONE
    assert t[(S.ITEMS, E.ACK_INVALID_SEQUENCE)] == (S.ITEMS, "ignore")
    assert t[(S.ITEMS, E.TIMEOUT)] == (S.ITEMS, "wait")
    assert t[(S.ITEMS, E.TIMEOUT_AFTER_LAST)] == (S.ITEMS, "repeat_last")
    assert t[(S.ITEMS, E.TIMEOUT_AFTER_REPEAT)] == (S.COUNT_SENT, "restart")


def test_px4_still_sending_our_download_is_ended_and_takes_the_upload() -> None:
    """A download whose final ACK was lost keeps PX4 sending for 5 s, and a count meanwhile gets
    ERROR ("IGN MISSION_COUNT: Busy"): the client ends it with OPERATION_CANCELLED and counts
    again. Found by ``bench mission`` against the real PX4 SITL under loss ("other failures")."""
    s = MissionServer(behaviour=PX4, config=CFG, mav=mav)
    s.set_plan(MissionType.MISSION, tuple(items(2)))
    s.receive(g(mav.MAVLink_mission_request_list_message(1, 1, 0)), 0.0)
    s.receive(g(mav.MAVLink_mission_request_int_message(1, 1, 0, 0)), 0.0)
    s.receive(g(mav.MAVLink_mission_request_int_message(1, 1, 1, 0)), 0.0)    # the final ACK never comes
    plan = items(3, lat0=480000000)
    seen: list[str] = []
    end, s = back_to_back(PX4, plan, lambda msg, where: seen.append(msg.get_type()) and False, server=s)
    assert end is not None and end.result is MissionResult.ACCEPTED and s.plan() == tuple(PX4.store(it) for it in plan)
    assert seen[:4] == ["MISSION_COUNT", "MISSION_ACK", "MISSION_ACK", "MISSION_COUNT"]   # ERROR; cancel, count


def test_px4_busy_again_because_our_cancel_was_lost_is_met_again() -> None:
    s = MissionServer(behaviour=PX4, config=CFG, mav=mav)
    s.set_plan(MissionType.MISSION, tuple(items(2)))
    for msg in (mav.MAVLink_mission_request_list_message(1, 1, 0), mav.MAVLink_mission_request_int_message(1, 1, 0, 0),
                mav.MAVLink_mission_request_int_message(1, 1, 1, 0)):
        s.receive(g(msg), 0.0)
    lost: list[Any] = []

    def lose_first_cancel(msg: Any, where: str) -> bool:
        if where == "to_server" and msg.get_type() == "MISSION_ACK" and not lost:
            lost.append(msg)
            return True
        return False

    plan = items(3, lat0=480000000)
    end, s = back_to_back(PX4, plan, lose_first_cancel, server=s)
    assert lost and end is not None and end.result is MissionResult.ACCEPTED
