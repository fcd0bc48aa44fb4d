"""The vehicle-side transfer machine without sockets, in each autopilot's profile."""

from __future__ import annotations

import math

from lavlink.mavlink.items import MissionItem, MissionType
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink.server import ARDUPILOT, IDEAL, PX4, MissionServer, ServerBehaviour, check_like_an_autopilot
from lavlink.mavlink.transfer import PlanAccepted, PlanCleared, PlanWritten, Step, UploadAborted
from lavlink.testing.plugin import from_peer
from tests.mav_helpers import CFG, GCS, g, items, mav, types


def server(behaviour: ServerBehaviour = IDEAL, **kw) -> MissionServer:
    return MissionServer(behaviour=behaviour, config=CFG, mav=mav, **kw)


def count_msg(n: int, mtype: int = 0, src: tuple[int, int] = GCS):
    return from_peer(mav.MAVLink_mission_count_message(1, 1, n, mtype), *src)


def item(it: MissionItem, src: tuple[int, int] = GCS):
    return from_peer(it.to_message(mav, 1, 1), *src)


def upload_all(s: MissionServer, plan: list[MissionItem], now: float = 0.0) -> Step:
    step = s.receive(count_msg(len(plan), int(plan[0].mission_type)), now)
    for it in plan:
        step = s.receive(item(it), now)
    return step


def request_list(mtype: int = 0):
    return g(mav.MAVLink_mission_request_list_message(1, 1, mtype))


def request_int(seq: int, mtype: int = 0):
    return g(mav.MAVLink_mission_request_int_message(1, 1, seq, mtype))


def run_out(s: MissionServer, now: float) -> tuple[float, list[Step]]:
    """Poll at every deadline until none is left (bounded)."""
    steps = []
    for _ in range(200):
        if s.deadline is None:
            break
        now = s.deadline
        steps.append(s.poll(now))
    return now, steps


# --- ideal: lavlink's forgiving vehicle ----------------------------------------------------------------

def test_ideal_keeps_old_plan_until_complete_and_serves_it_meanwhile() -> None:
    s = server()
    old = items(2)
    step = upload_all(s, old)
    assert types(step) == ["MISSION_ACK"] and step.send[0].type == 0 and step.send[0].target_system == 255
    assert PlanAccepted(MissionType.MISSION, tuple(old), GCS) in step.events
    new = items(4, lat0=480000000)
    step = s.receive(count_msg(4), 1.0)
    assert types(step) == ["MISSION_REQUEST_INT"] and step.send[0].seq == 0
    s.receive(item(new[0]), 1.0)
    s.receive(item(new[1]), 1.0)
    assert s.plan() == tuple(old) and s.uploading() and s.complete()
    assert s.receive(request_list(), 1.0).send[0].count == 2


def test_ideal_re_requests_expected_after_out_of_order_item_and_ignores_duplicates() -> None:
    s = server()
    plan = items(3)
    s.receive(count_msg(3), 0.0)
    s.receive(item(plan[0]), 0.0)
    step = s.receive(item(plan[2]), 0.0)
    assert types(step) == ["MISSION_REQUEST_INT"] and step.send[0].seq == 1
    assert s.receive(item(plan[0]), 0.0) == Step()
    s.receive(item(plan[1]), 0.0)
    step = s.receive(item(plan[2]), 0.0)
    assert s.plan() == tuple(plan) and any(isinstance(e, PlanAccepted) for e in step.events)


def test_ideal_answers_repeats_and_a_repeated_last_item_after_a_lost_ack() -> None:
    s = server()
    plan = items(2)
    upload_all(s, plan)
    step = s.receive(item(plan[1]), 0.5)
    assert types(step) == ["MISSION_ACK"] and step.send[0].type == 0
    s.receive(request_list(), 1.0)
    one = s.receive(request_int(1), 1.0)
    two = s.receive(g(mav.MAVLink_mission_request_message(1, 1, 1, 0)), 1.0)
    assert types(one) == ["MISSION_ITEM_INT"] and types(two) == ["MISSION_ITEM"]
    assert one.send[0].seq == two.send[0].seq == 1 and math.isclose(two.send[0].x, plan[1].lat_deg, abs_tol=1e-6)


def test_count_zero_clears_and_clear_all() -> None:
    s = server()
    upload_all(s, items(2))
    step = s.receive(count_msg(0), 0.0)
    assert s.plan() == () and any(isinstance(e, PlanCleared) for e in step.events) and step.send[0].type == 0
    upload_all(s, items(2))
    step = s.receive(g(mav.MAVLink_mission_clear_all_message(1, 1, 0)), 0.0)
    assert s.plan() == () and step.send[0].type == 0


def test_mission_and_fence_are_kept_apart() -> None:
    s = server()
    mission, fence = items(3), items(2, MissionType.FENCE)
    upload_all(s, mission)
    upload_all(s, fence)
    assert s.plan(MissionType.MISSION) == tuple(mission) and s.plan(MissionType.FENCE) == tuple(fence)
    s.receive(g(mav.MAVLink_mission_clear_all_message(1, 1, 1)), 0.0)
    assert s.plan(MissionType.MISSION) == tuple(mission) and s.plan(MissionType.FENCE) == ()
    s.receive(count_msg(1, 0), 0.0)
    s.receive(item(fence[0]), 0.0)       # a fence item does not feed a mission upload
    assert s.uploading(MissionType.MISSION) and s.plan() == tuple(mission)


def test_ideal_re_requests_on_timeout_then_gives_up_keeping_old_plan() -> None:
    s = server()
    old = items(1)
    upload_all(s, old)
    s.receive(count_msg(2), 10.0)
    step = s.poll(s.deadline)
    assert types(step) == ["MISSION_REQUEST_INT"] and step.send[0].seq == 0
    now, steps = run_out(s, 10.0)
    assert s.plan() == tuple(old)
    assert any(isinstance(e, UploadAborted) and e.result is MissionResult.TIMEOUT for e in steps[-1].events)
    assert now - 10.0 >= CFG.timeout_s * (CFG.retries + 1) - 1e-9


def test_no_space_unsupported_type_and_validation() -> None:
    s = server(capacity=2, validate=check_like_an_autopilot)
    assert s.receive(count_msg(3), 0.0).send[0].type == MissionResult.NO_SPACE
    step = s.receive(count_msg(1, 2), 0.0)  # rally: not served
    assert step.send[0].type == MissionResult.UNSUPPORTED and step.send[0].mission_type == 2
    for bad, code in ((MissionItem(0, 16, frame=1), MissionResult.UNSUPPORTED_FRAME),
                      (MissionItem(0, 16, 950_000_000, 0, 100.0), MissionResult.INVALID_PARAM5_X),
                      (MissionItem(0, 16, 0, 1_850_000_000, 100.0), MissionResult.INVALID_PARAM6_Y),
                      (MissionItem(0, 16, 0, 0, math.nan), MissionResult.INVALID_PARAM7),
                      (MissionItem(0, 16, 0, 0, 100.0, param2=math.nan), MissionResult.INVALID_PARAM2)):
        s.receive(count_msg(1), 0.0)
        step = s.receive(item(bad), 0.0)
        assert step.send[0].type == code and s.plan() == () and not s.uploading()


def test_stray_and_malformed_messages_are_ignored() -> None:
    for behaviour in (IDEAL, PX4, ARDUPILOT):
        s = server(behaviour)
        for msg in (request_int(0), g(mav.MAVLink_mission_ack_message(1, 1, 0, 0)), item(items(1)[0]),
                    count_msg(1, 9), g(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))):
            step = s.receive(msg, 0.0)
            assert not any(m.get_type() == "MISSION_ITEM_INT" for m in step.send)
        assert s.plan() == ()


def test_a_second_peer_never_takes_over_an_upload() -> None:
    for behaviour, code in ((IDEAL, MissionResult.DENIED), (ARDUPILOT, MissionResult.DENIED), (PX4, MissionResult.ERROR)):
        s = server(behaviour)
        s.receive(count_msg(2), 0.0)
        s.receive(item(items(2)[0]), 0.0)
        step = s.receive(count_msg(1, src=(42, 190)), 0.1)
        assert types(step) == ["MISSION_ACK"] and step.send[0].type == code and step.send[0].target_system == 42
        assert s.uploading() and s.receive(item(items(2)[1]), 0.2).send[0].type == 0   # the first one completes


# --- ArduPilot -------------------------------------------------------------------------------------------

def test_ardupilot_truncates_at_the_count_and_writes_in_place() -> None:
    s = server(ARDUPILOT)
    old = items(5)
    upload_all(s, old)
    new = items(3, lat0=480000000)
    step = s.receive(count_msg(3), 1.0)
    assert types(step) == ["MISSION_REQUEST"] and step.send[0].seq == 0          # the legacy request
    assert s.plan() == tuple(old[:3]) and not s.complete()                         # truncated
    assert any(isinstance(e, PlanWritten) for e in step.events)
    s.receive(item(new[0]), 1.0)
    step = s.receive(item(new[1]), 1.0)
    assert [it.lat_e7 for it in s.plan()] == [new[0].lat_e7, new[1].lat_e7, old[2].lat_e7]   # a splice, in force
    step = s.receive(item(new[2]), 1.0)
    assert s.plan() == tuple(new) and s.complete() and step.send[0].type == 0


def test_ardupilot_nacks_an_unexpected_item_and_keeps_the_transfer_open() -> None:
    s = server(ARDUPILOT)
    plan = items(3)
    s.receive(count_msg(3), 0.0)
    s.receive(item(plan[0]), 0.0)
    step = s.receive(item(plan[0]), 0.1)                 # a duplicate
    assert types(step) == ["MISSION_ACK"] and step.send[0].type == MissionResult.INVALID_SEQUENCE
    assert s.uploading()
    s.receive(item(plan[1]), 0.2)
    assert s.receive(item(plan[2]), 0.3).send[0].type == 0


def test_ardupilot_re_requests_every_second_and_gives_up_after_eight() -> None:
    s = server(ARDUPILOT)
    old = items(4)
    upload_all(s, old)
    s.receive(count_msg(4), 100.0)
    s.receive(item(items(4, lat0=480000000)[0]), 100.0)
    times = []
    for _ in range(20):
        t = s.deadline
        step = s.poll(t)
        if any(m.get_type() == "MISSION_ACK" for m in step.send):
            assert step.send[0].type == MissionResult.OPERATION_CANCELLED
            break
        assert types(step) == ["MISSION_REQUEST"] and step.send[0].seq == 1
        times.append(t)
    assert [round(b - a, 6) for a, b in zip([100.0] + times, times)] == [1.0] * len(times)
    assert math.isclose(t - 100.0, 8.0) and not s.uploading()
    assert not s.complete() and s.plan()[0].lat_e7 == 480000000                 # partial, left in force


def test_ardupilot_while_receiving_denies_downloads_and_ignores_a_cancel() -> None:
    s = server(ARDUPILOT)
    s.receive(count_msg(3), 0.0)
    assert s.receive(request_list(), 0.1).send[0].type == MissionResult.DENIED
    assert s.receive(request_int(0), 0.1).send[0].type == MissionResult.DENIED
    s.receive(g(mav.MAVLink_mission_ack_message(1, 1, 15, 0)), 0.2)   # "not used" by ArduPilot
    assert s.uploading()
    step = s.receive(count_msg(2), 0.3)                                 # the same peer may start over
    assert types(step) == ["MISSION_REQUEST"] and step.send[0].seq == 0


def test_ardupilot_answers_an_item_when_idle_with_error_even_a_repeated_last_one() -> None:
    """``GCS_MAVLINK::handle_mission_item``: not receiving -> MISSION_ACK ERROR (seen on the real
    ArduPlane after a lost final ACK); the plan it holds is untouched."""
    s = server(ARDUPILOT)
    plan = items(2)
    upload_all(s, plan)
    for stray in (plan[1], plan[0]):
        step = s.receive(item(stray), 0.5)
        assert types(step) == ["MISSION_ACK"] and step.send[0].type == MissionResult.ERROR
    assert s.plan() == tuple(ARDUPILOT.store(it) for it in plan) and s.complete()


def test_ardupilot_downloads_are_stateless_with_float_frame_codes_and_stored_values() -> None:
    s = server(ARDUPILOT)
    plan = [MissionItem.waypoint(0, 47.0, 8.0, 0.0),
            MissionItem.waypoint(1, 47.1, 8.1, 120.456, acceptance_m=12.7),
            MissionItem.loiter(2, 47.2, 8.2, 120.0, 150.6, clockwise=False)]
    upload_all(s, plan)
    assert s.receive(request_list(), 1.0).send[0].count == 3
    got = [s.receive(request_int(seq), 1.0).send[0] for seq in (2, 0, 1)]   # any order
    assert [m.frame for m in got] == [3, 3, 3]
    loiter, _, wp = got
    assert loiter.param3 == -150.0 and wp.param2 == 12.0 and math.isclose(wp.z, 120.45, abs_tol=1e-4)
    assert wp.x == plan[1].lat_e7                                           # x/y still degE7
    step = s.receive(request_int(3), 1.0)                                   # beyond: the count, then ERROR
    assert types(step) == ["MISSION_COUNT", "MISSION_ACK"] and step.send[1].type == MissionResult.ERROR


# --- PX4 -------------------------------------------------------------------------------------------------

def test_px4_is_atomic_requests_int_and_ignores_an_unexpected_item() -> None:
    s = server(PX4)
    old = items(3)
    upload_all(s, old)
    new = items(3, lat0=480000000)
    assert types(s.receive(count_msg(3), 1.0)) == ["MISSION_REQUEST_INT"]
    s.receive(item(new[0]), 1.0)
    assert s.receive(item(new[2]), 1.0) == Step()                            # ignored, no NACK
    assert s.plan() == tuple(old) and s.complete()
    s.receive(item(new[1]), 1.0)
    s.receive(item(new[2]), 1.0)
    assert s.plan() == tuple(new)


def test_px4_re_requests_every_quarter_second_and_gives_up_silently() -> None:
    s = server(PX4)
    s.receive(count_msg(2), 0.0)
    assert math.isclose(s.deadline, 0.25)
    now, steps = run_out(s, 0.0)
    assert math.isclose(now, 5.0) and not s.uploading()
    assert not any(m.get_type() == "MISSION_ACK" for st in steps for m in st.send)


def test_px4_ignores_a_download_while_receiving_and_a_repeated_count_after_item_0() -> None:
    s = server(PX4)
    s.receive(count_msg(3), 0.0)
    assert types(s.receive(count_msg(3), 0.1)) == ["MISSION_REQUEST"]       # item 0 not in yet: asked again
    #                                                                           (legacy: a fresh link)
    s.receive(item(items(3)[0]), 0.2)
    assert s.receive(request_list(), 0.3) == Step()
    step = s.receive(count_msg(3), 0.4)
    assert step.send[0].type == MissionResult.ERROR and s.uploading()       # busy, the upload goes on


def test_px4_acks_a_repeated_last_item_and_its_downloads_follow_the_sequence() -> None:
    s = server(PX4)
    plan = items(3)
    upload_all(s, plan)
    assert s.receive(item(plan[2]), 0.5).send[0].type == 0
    s.receive(request_list(), 1.0)
    assert types(s.receive(request_int(0), 1.0)) == ["MISSION_ITEM_INT"]
    assert types(s.receive(request_int(0), 1.0)) == ["MISSION_ITEM_INT"]    # a repeat is fine
    assert s.receive(request_int(2), 1.0).send[0].type == MissionResult.ERROR

