"""The bridge's desk (answers to operator tools) and the operator's exchanges, without sockets:
real MAVLink 2 frames packed and parsed, real ingestion and world updates, fake cycle outcomes."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import pytest

from lavlink.bridge.bridge import BridgeStats
from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.core import CycleOutcome, Job, PlanState
from lavlink.bridge.desk import (
    Ack,
    BridgeView,
    CoreView,
    CounterItem,
    CycleReport,
    Desk,
    StatusAnswer,
    ThreatItem,
)
from lavlink.bridge.ingest import Ingestor, Rejected
from lavlink.bridge.desk_wire import to_mavlink
from lavlink.bridge.world import FenceSet, ThreatTrack, ThreatUpsert, World, apply
from lavlink.mavlink.items import deg_to_e7
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink import lav_codes as codes
from lavlink.operator.protocol import (
    ADD,
    CLEAR,
    MOVE,
    REMOVE,
    CommandExchange,
    ListExchange,
    StatusExchange,
    TargetCommand,
    ThreatCommand,
    status_json,
)
from lavlink.mavlink.signing import SigningStats
from tests.bridge_helpers import MAV, wire

OPERATOR = (255, 190)
BRIDGE = (1, 195)
READY = dict(in_flight_version=None, replan_pending=False, not_ready=None)


def lav_threat(tid: int, lat: float = 47.4, lon: float = 8.6, radius: float = 1000.0, *, action: int = ADD,
               ttl: float = 0.0, src: tuple[int, int] = OPERATOR) -> Any:
    return wire(MAV.MAVLink_lav_threat_message(0, tid, action, deg_to_e7(lat), deg_to_e7(lon), radius, 1.0, 0.0, 0.0,
                                               ttl), src)


class Rig:
    """Ingestion and the desk on one world, as the bridge's world thread runs them."""

    def __init__(self, config: BridgeConfig | None = None) -> None:
        self.config = config or BridgeConfig()
        self.ingestor = Ingestor(self.config)
        self.desk = Desk(self.config)
        self.world = World()

    def send(self, msg: Any, now: float = 0.0) -> list[Any]:
        before = self.world
        outcome = self.ingestor.ingest(msg, before, now)
        if outcome is not None and not isinstance(outcome, Rejected):
            self.world = apply(self.world, outcome)
        return self.desk.on_command(msg, outcome, before, self.world, now)

    def tick(self, now: float = 0.1, **view: Any) -> list[Any]:
        return self.desk.tick(CoreView(world=self.world, **{**READY, **view}), now)


def outcome(world: World, cycle: int = 2, *, state: int = PlanState.ACTIVE, on_vehicle: bool = True) -> CycleOutcome:
    return CycleOutcome(job=Job(cycle, world, ("threat added",), 0.0), state=state, upload=MissionResult.ACCEPTED,
                        uploaded=True, on_vehicle=on_vehicle, planning_ms=40.0, upload_ms=20.0)


def test_an_accepted_threat_is_acknowledged_and_then_reported_with_the_cycle_that_carried_it() -> None:
    rig = Rig()
    ack, = rig.send(lav_threat(7))
    assert isinstance(ack, Ack) and ack.result == codes.ACCEPTED and ack.changed
    assert (ack.target, ack.command, ack.threat_id, ack.action) == (OPERATOR, codes.MSG_LAV_THREAT, 7, ADD)
    assert ack.text == "threat lav:255:7 added"
    # a replan is waiting for its debounce, then running: nothing to say yet
    assert rig.tick(replan_pending=True) == []
    assert rig.tick(in_flight_version=rig.world.version) == []
    report, = rig.desk.on_outcome(outcome(rig.world, 2), 0.5)
    assert isinstance(report, CycleReport) and report.kind == codes.KIND_CYCLE
    assert (report.target, report.command, report.threat_id, report.cycle) == (OPERATOR, codes.MSG_LAV_THREAT, 7, 2)
    assert report.on_vehicle and report.upload == MissionResult.ACCEPTED and report.state == PlanState.ACTIVE
    assert "replan 2: active" in report.text and "(threat added)" in report.text
    assert rig.desk.pending == 0 and rig.desk.on_outcome(outcome(rig.world, 3), 0.6) == []


def test_a_superseded_cycle_is_covered_by_the_newer_one_and_an_older_cycle_never_answers() -> None:
    rig = Rig()
    old_world = rig.world
    rig.send(lav_threat(1))
    rig.send(lav_threat(2, lat=47.5))
    # a cycle of a world before the commands ends: it does not carry them
    assert rig.desk.on_outcome(outcome(old_world, 1), 0.2) == []
    reports = rig.desk.on_outcome(outcome(rig.world, 3), 0.3)     # cycle 2 was superseded, 3 carries both
    assert sorted(r.threat_id for r in reports) == [1, 2] and {r.cycle for r in reports} == {3}


@pytest.mark.parametrize("msg, code, text", [
    (lav_threat(1, radius=-5.0), 4, "radius out of range"),
    (lav_threat(1, radius=float("nan")), 3, "non-finite field"),
    (lav_threat(1, action=9), 8, "unknown action"),
    (lav_threat(1, ttl=-1.0), 10, "ttl out of range"),
    (lav_threat(1, ttl=float("inf")), 10, "ttl out of range"),
    (lav_threat(3, action=MOVE), 11, "unknown threat id"),
    (wire(MAV.MAVLink_lav_target_message(deg_to_e7(47.5), deg_to_e7(8.6), -10.0, 0.0), OPERATOR), 9,
     "altitude out of range"),
])
def test_a_rejected_command_is_answered_with_its_reason_code_and_changes_nothing(msg: Any, code: int, text: str) -> None:
    rig = Rig()
    before = rig.world
    ack, = rig.send(msg)
    assert ack.result == codes.REJECTED and (ack.reason, ack.text) == (code, text) and not ack.changed
    assert rig.world is before and rig.desk.pending == 0 and rig.tick() == []


def test_source_allow_list_rejections_are_answered_too() -> None:
    config = BridgeConfig()
    rig = Rig(replace(config, security=replace(config.security, sources=(250,))))
    ack, = rig.send(lav_threat(1))
    assert (ack.result, ack.reason, ack.text) == (codes.REJECTED, 1, "source not allowed")


def test_commands_no_cycle_will_carry_are_answered_at_the_next_tick() -> None:
    rig = Rig()
    rig.send(lav_threat(1))
    far, = rig.tick()                  # no replan waits and none runs: the change is far from the route
    assert far.kind == codes.KIND_NO_REPLAN and far.threat_id == 1 and "does not touch the route" in far.text
    ack, same = rig.send(lav_threat(1))            # the same threat again: nothing changed, said at once
    assert not ack.changed and same.kind == codes.KIND_NO_REPLAN and rig.desk.pending == 0
    rig.send(lav_threat(2))
    wait, = rig.tick(not_ready="no target yet")
    assert wait.kind == codes.KIND_NOT_READY and "no target yet" in wait.text
    rig.send(lav_threat(3))            # a cycle running an older world does not hold the answer back
    assert rig.tick(in_flight_version=rig.world.version - 1)[0].kind == codes.KIND_NO_REPLAN


def test_a_cycle_that_never_ends_is_reported_as_no_result_after_the_wait() -> None:
    config = BridgeConfig()
    rig = Rig(replace(config, desk=replace(config.desk, report_wait_s=5.0)))
    rig.send(lav_threat(1), now=0.0)
    assert rig.tick(4.0, replan_pending=True) == []
    late, = rig.tick(6.0, replan_pending=True)
    assert late.kind == codes.KIND_NO_RESULT and rig.desk.pending == 0


def test_move_keeps_radius_and_expiry_remove_and_clear_report_what_they_did() -> None:
    rig = Rig()
    rig.send(lav_threat(1, radius=1500.0, ttl=10.0), now=0.0)
    rig.send(lav_threat(2, lat=47.3), now=0.0)
    ack = rig.send(lav_threat(1, 47.45, 8.65, 0.0, action=MOVE), now=1.0)[0]
    moved = rig.world.threat("lav:255:1")
    assert ack.text == "threat lav:255:1 moved" and moved is not None
    assert (moved.lat_deg, moved.lon_deg, moved.radius_m) == (pytest.approx(47.45), pytest.approx(8.65), 1500.0)
    assert rig.desk.expires_in("lav:255:1", 1.0) == pytest.approx(9.0)
    assert rig.desk.expired(rig.world, 9.9) == [] and rig.desk.expired(rig.world, 10.0) == ["lav:255:1"]
    assert rig.send(lav_threat(9, action=REMOVE))[0].text == "no threat lav:255:9: nothing removed"
    # another sender's threats are not this sender's to clear
    rig.send(lav_threat(5, src=(250, 190)))
    ack = rig.send(lav_threat(0, action=CLEAR))[0]
    assert ack.text == "cleared 2 threats of system 255" and [t.key for t in rig.world.threats] == ["lav:250:5"]


def test_threat_list_answers_every_source_with_age_and_expiry_and_is_throttled() -> None:
    rig = Rig()
    rig.send(lav_threat(4, ttl=60.0), now=10.0)
    w = apply(rig.world, ThreatUpsert(ThreatTrack("adsb:00ABCD", "adsb", 47.2, 8.2, 1500.0, stamp_s=11.0)))
    w = apply(w, FenceSet((ThreatTrack("fence:1:3", "fence", 47.1, 8.1, 800.0),), owner=1))
    request = wire(MAV.MAVLink_lav_threat_list_request_message(*BRIDGE, 77), OPERATOR)
    view = BridgeView(world=w, stats=BridgeStats(), last_good=None, uptime_s=1.0, listen_signed=True,
                      vehicle_signed=False)
    items = rig.desk.on_request(request, view, 12.0)
    assert [i.request_id for i in items] == [77] * 3 and [i.count for i in items] == [3] * 3
    lav, adsb, fence = items
    assert (lav.source, lav.source_system, lav.threat_id, lav.age_s, lav.expires_in_s) == \
        (codes.SOURCE_LAV, 255, 4, 2.0, 58.0)
    assert (adsb.source, adsb.threat_id, adsb.age_s, adsb.expires_in_s) == (codes.SOURCE_ADSB, 0xABCD, 1.0, 9.0)
    assert fence.source == codes.SOURCE_FENCE and math.isnan(fence.age_s) and math.isnan(fence.expires_in_s)
    assert rig.desk.on_request(request, view, 12.05) == [] and rig.desk.throttled == 1
    empty = rig.desk.on_request(request, replace(view, world=World()), 13.0)
    assert [(i.count, i.index) for i in empty] == [(0, 0)]


def stats() -> BridgeStats:
    s = BridgeStats(cycles=3, uploads_accepted=2, uploads_failed=1, state=PlanState.ACTIVE)
    s.rejected = {"radius out of range": 2}
    s.dropped = {"rate limit (source 9)": 5}
    s.signing = {"listen": SigningStats(good=10, wrong_key=4)}
    return s


def test_status_answer_round_trips_over_the_wire_into_the_documented_json() -> None:
    rig = Rig()
    rig.send(lav_threat(1))
    w = rig.world
    s = stats()
    s.outcomes = [outcome(w, 1), replace(outcome(w, 2), state=PlanState.SUPERSEDED), outcome(w, 3)]
    good = s.outcomes[-1]
    view = BridgeView(world=w, stats=s, last_good=good, uptime_s=42.0, listen_signed=True, vehicle_signed=False)
    status = StatusExchange(MAV, target=BRIDGE)
    sent = status.poll(0.0).send
    req = {m.get_type(): wire(m, OPERATOR) for m in sent}
    answers = rig.desk.on_request(req["LAV_STATUS_REQUEST"], view, 50.0) + \
        rig.desk.on_request(req["LAV_THREAT_LIST_REQUEST"], view, 50.0)
    assert isinstance(answers[0], StatusAnswer) and answers[0].cycles_sent == 2       # the superseded one left out
    assert sum(isinstance(a, CounterItem) for a in answers) == answers[0].counters_sent == 6
    for a in answers:
        status.receive(wire(to_mavlink(a, MAV), BRIDGE), 50.1)
    assert status.done
    j = status_json(status.info, "udpout:127.0.0.1:14560")
    assert j["bridge"]["state"] == "active" and j["bridge"]["uptime_s"] == 42.0
    assert j["links"] == {"listen_signed": True, "vehicle_signed": False, "vehicle_lost": False, "heartbeat_age_s": None}
    assert j["counts"]["cycles"] == 3 and j["counts"]["rejected"] == 2 and j["counts"]["signing_rejected"] == 4
    assert j["plan"]["cycle"] == 3 and [c["cycle"] for c in j["recent_cycles"]] == [1, 3]
    assert j["counters"]["signing"]["listen wrong_key"] == 4 and j["counters"]["dropped"] == {"rate limit (source 9)": 5}
    assert [t["key"] for t in j["threats"]] == ["lav:255:1"] and j["vehicle"]["lat_deg"] is None


def test_command_exchange_resends_until_acknowledged_and_settles_on_its_own_report() -> None:
    cmd = ThreatCommand(ADD, 5, 47.4, 8.6, 1000.0, ttl_s=30.0)
    ex = CommandExchange(cmd, MAV, resend_s=1.0)
    first = ex.poll(0.0).send
    assert len(first) == 1 and first[0].ttl == 30.0 and ex.poll(0.5).send == [] and len(ex.poll(1.0).send) == 1
    rig = Rig()
    ack, = rig.send(wire(first[0], OPERATOR))
    other = Ack(OPERATOR, codes.MSG_LAV_THREAT, 0, 6, ADD, codes.ACCEPTED, 0, True, "threat lav:255:6 added")
    ex.receive(wire(to_mavlink(other, MAV), BRIDGE), 1.1)             # someone else's answer
    assert ex.ack is None
    ex.receive(wire(to_mavlink(ack, MAV), BRIDGE), 1.2)
    assert ex.ack is not None and ex.ack.accepted and not ex.done and ex.poll(5.0).send == []
    report, = rig.desk.on_outcome(outcome(rig.world, 4), 2.0)
    ex.receive(wire(to_mavlink(report, MAV), BRIDGE), 2.1)
    assert ex.done and ex.ok and ex.report.cycle == 4 and "the vehicle ACCEPTED the new plan" in ex.report.line()
    failed = CommandExchange(cmd, MAV)
    failed.poll(0.0)
    failed.receive(wire(to_mavlink(ack, MAV), BRIDGE), 0.1)
    failed.receive(wire(to_mavlink(replace(report, on_vehicle=False, state=PlanState.ERROR), MAV), BRIDGE), 0.2)
    assert failed.done and not failed.ok


def test_a_target_command_is_acknowledged_and_a_rejection_settles_the_exchange() -> None:
    rig = Rig()
    ex = CommandExchange(TargetCommand(47.5, 8.7, 150.0, 250.0), MAV)
    ack, = rig.send(wire(ex.poll(0.0).send[0], OPERATOR))
    assert (ack.command, ack.text, ack.changed) == (codes.MSG_LAV_TARGET, "target set", True)
    assert rig.world.target is not None and rig.world.target.loiter_radius_m == 250.0
    bad = CommandExchange(ThreatCommand(ADD, 1, 47.4, 8.6, 1e9), MAV)
    nack, = rig.send(wire(bad.poll(0.0).send[0], OPERATOR))
    bad.receive(wire(to_mavlink(nack, MAV), BRIDGE), 0.1)
    assert bad.done and not bad.ok and bad.ack.reason == "RADIUS"


def test_list_exchange_asks_again_when_an_item_is_lost() -> None:
    rig = Rig()
    for i in range(3):
        rig.send(lav_threat(i + 1, lat=47.4 + 0.01 * i))
    view = BridgeView(world=rig.world, stats=BridgeStats(), last_good=None, uptime_s=0.0, listen_signed=True,
                      vehicle_signed=False)
    ex = ListExchange(MAV, resend_s=1.0)
    items = rig.desk.on_request(wire(ex.poll(0.0).send[0], OPERATOR), view, 0.0)
    for item in items[:2]:                                   # the third is lost
        ex.receive(wire(to_mavlink(item, MAV), BRIDGE), 0.1)
    assert not ex.done
    again = ex.poll(1.0).send
    for item in rig.desk.on_request(wire(again[0], OPERATOR), view, 1.0):
        ex.receive(wire(to_mavlink(item, MAV), BRIDGE), 1.1)
    assert ex.done and [t.key for t in ex.threats] == ["lav:255:1", "lav:255:2", "lav:255:3"]


def test_every_answer_fits_its_message() -> None:
    long = "x" * 200
    answers = [Ack(OPERATOR, 43000, 300, 2**32 - 1, 3, 1, 255, False, long),
               CycleReport(OPERATOR, codes.KIND_NO_RESULT, long, items=10**6, threats=10**6),
               ThreatItem(OPERATOR, 70000, 1, 2, 5, codes.SOURCE_ADSB, 0, -89.9, -179.9, 1.0, 2.0, 3.0, 4.0)]
    for a in answers:
        msg = wire(to_mavlink(a, MAV), BRIDGE)
        assert msg.get_type() in ("LAV_ACK", "LAV_CYCLE", "LAV_THREAT_ITEM")


def test_the_ttl_extension_keeps_lav_threat_compatible_with_senders_that_lack_it() -> None:
    # the CRC extra of LAV_THREAT is that of the message without ttl (extensions are outside it) ...
    assert MAV.MAVLink_lav_threat_message.crc_extra == 213
    # ... and a frame packed without the extension (a sender with the old dialect) reads ttl = 0
    frame = bytearray(MAV.MAVLink_lav_threat_message(0, 1, 0, 474000000, 86000000, 500.0, 1.0, 0.0, 0.0, 0.0)
                      .pack(MAV.MAVLink(None, srcSystem=255, srcComponent=190)))
    msg = MAV.MAVLink(None).parse_buffer(bytes(frame))[0]
    assert msg.ttl == 0.0 and msg.radius == 500.0
    ids = [getattr(MAV, f"MAVLINK_MSG_ID_{n}") for n in ("LAV_ACK", "LAV_CYCLE", "LAV_THREAT_LIST_REQUEST",
                                                          "LAV_THREAT_ITEM", "LAV_STATUS_REQUEST", "LAV_STATUS",
                                                          "LAV_COUNTER")]
    from pymavlink.dialects.v20 import all as everything
    assert ids == list(range(43003, 43010)) and not set(ids) & set(everything.mavlink_map)


def test_a_resent_command_reports_the_cycle_of_the_first_frame_not_its_own_echo() -> None:
    rig = Rig()
    ex = CommandExchange(ThreatCommand(ADD, 5, 47.4, 8.6, 1000.0), MAV, resend_s=1.0)
    first = ex.poll(0.0).send[0]
    ack1, = rig.send(wire(first, OPERATOR))           # this acknowledgement is lost
    resent = ex.poll(1.0).send[0]
    ack2, echo = rig.send(wire(resent, OPERATOR))     # the resend finds the threat in force
    ex.receive(wire(to_mavlink(ack2, MAV), BRIDGE), 1.1)
    ex.receive(wire(to_mavlink(echo, MAV), BRIDGE), 1.1)
    assert not ex.done                                # held back: the first frame's cycle may come
    report, = rig.desk.on_outcome(outcome(rig.world, 6), 1.5)
    ex.receive(wire(to_mavlink(report, MAV), BRIDGE), 1.6)
    assert ex.done and ex.ok and ex.report.cycle == 6
    late = CommandExchange(ThreatCommand(ADD, 5, 47.4, 8.6, 1000.0), MAV, resend_s=1.0)
    late.poll(0.0), late.poll(1.0)
    late.receive(wire(to_mavlink(ack2, MAV), BRIDGE), 1.1)
    late.receive(wire(to_mavlink(echo, MAV), BRIDGE), 1.1)
    late.poll(3.0)
    assert not late.done
    late.poll(4.2)                                    # no cycle came: nothing had changed after all
    assert late.done and late.ok and late.report.kind == "no replan"
