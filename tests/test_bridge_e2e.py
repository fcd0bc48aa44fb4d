"""The bridge end to end over real UDP on 127.0.0.1: the SITL vehicle, the bridge, a threat feed."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np
import pytest

from lavlink.bridge.bridge import PlanState
from lavlink.mavlink.items import same_mission
from lavlink.mavlink.statustext import StatusTextAssembler
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions
from tests.bridge_helpers import HOME, MAV, TARGET_EN, Rig, avoids, geo, rig_context, wait_until

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes


@pytest.fixture
def rig() -> Iterator[Rig]:
    with rig_context() as r:
        yield r


@pytest.fixture
def fast_rig() -> Iterator[Rig]:
    with rig_context(speedup=80.0) as r:     # 2.4 km of flight per wall second
        yield r



def test_threat_on_the_route_is_avoided_and_never_entered(fast_rig: Rig) -> None:
    rig = fast_rig
    assert rig.wait_accepted(1), "no initial plan"
    first = rig.bridge.last_good
    assert first is not None and first.mission is not None
    assert rig.holds(first.mission.items)
    straight = rig.route_en(first.mission.items)
    # a threat 10 km ahead, right on the route
    ahead = (10_000.0, float(np.interp(10_000.0, straight[:, 0], straight[:, 1])))
    rig.threat(1, *ahead, 2000.0)
    # (how fast: lavlink bench bridge measures it; a test must not depend on the machine's speed)
    assert wait_until(lambda: (g := rig.bridge.last_good) is not None and g.job.world.threat("lav:250:1")
                      is not None and rig.holds(g.mission.items), 10.0), "no new plan"
    good = rig.bridge.last_good
    assert good is not None and good.mission is not None and good.result is not None and good.result.feasible
    route = np.vstack([rig.vehicle_en(), rig.route_en(good.mission.items)])
    assert avoids(route, ahead, 2000.0)
    # the mission on the vehicle, downloaded over MAVLink, is the one the bridge reports
    done = rig.bridge.missions.download()
    assert done.result.name == "ACCEPTED" and same_mission(done.items, good.mission.items, home_at_seq0=True)
    # fly past the threat: the track never enters the circle
    track: list[np.ndarray] = []
    assert wait_until(lambda: (track.append(rig.vehicle_en()) or rig.vehicle_en()[0] > 14_000), 30.0, 0.05)
    clearance = min(math.dist(p, ahead) for p in track) - 2000.0
    assert clearance > 0, clearance


def test_sync_with_cycles_returns_when_what_was_taken_in_has_been_planned_and_uploaded(rig: Rig) -> None:
    """``Bridge.sync(cycles=True)``: an event for "the world is quiet", so that a caller (the fuzz
    harness, a test) need not guess how long planning and an upload take."""
    assert rig.wait_accepted(1), "no initial plan"
    assert rig.bridge.sync(10.0, cycles=True)
    cycles = rig.bridge.snapshot().cycles
    rig.threat(7, 10_000.0, 0.0, 1500.0)
    assert wait_until(lambda: rig.bridge.world.threat("lav:250:7") is not None, 5.0)   # over UDP: taken in
    assert rig.bridge.sync(10.0, cycles=True)
    # no wait: the cycle on that world has ended, its plan is on the vehicle
    good = rig.bridge.last_good
    assert rig.bridge.snapshot().cycles > cycles
    assert good is not None and good.mission is not None and good.job.world.threat("lav:250:7") is not None
    assert rig.holds(good.mission.items)


def test_remove_move_and_retarget_each_replan_sensibly(rig: Rig) -> None:
    assert rig.wait_accepted(1)
    rig.threat(1, 15_000.0, 0.0, 3000.0)
    assert rig.wait_accepted(2)
    around = rig.bridge.last_good
    assert around is not None and around.result is not None
    detour_cost = around.result.cost
    # moved: the new plan avoids the new position
    rig.threat(1, 15_000.0, 2500.0, 3000.0)
    assert rig.wait_accepted(3)
    moved = rig.bridge.last_good
    assert moved is not None and moved.mission is not None
    assert avoids(np.vstack([rig.vehicle_en(), rig.route_en(moved.mission.items)]), (15_000.0, 2500.0), 3000.0)
    # removed: back to (nearly) the straight line, cheaper than the detour
    rig.feed.remove(1)
    assert rig.wait_accepted(4)
    clear = rig.bridge.last_good
    assert clear is not None and clear.result is not None and clear.result.cost < detour_cost
    assert clear.result.threat_cost == 0
    # new target: the mission now ends in a loiter there
    new_target = geo(20_000.0, 15_000.0)
    rig.feed.target(*new_target, 150.0, 400.0)
    assert rig.wait_accepted(5)
    last = rig.bridge.last_good
    assert last is not None and last.mission is not None
    loiter = last.mission.items[-1]
    assert loiter.command == 17 and loiter.param3 == 400.0
    assert (loiter.lat_deg, loiter.lon_deg) == pytest.approx(new_target, abs=2e-7)
    assert rig.holds(last.mission.items)


def test_bad_threat_messages_are_rejected_counted_and_change_nothing(rig: Rig) -> None:
    assert rig.wait_accepted(1)
    before = rig.bridge.snapshot()
    mission = rig.vehicle.mission()
    lat, lon = geo(10_000.0, 0.0)
    e7 = (round(lat * 1e7), round(lon * 1e7))
    rig.feed.raw([
        MAV.MAVLink_lav_threat_message(0, 1, 0, *e7, float("nan"), 1.0, 0.0, 0.0),
        MAV.MAVLink_lav_threat_message(0, 2, 0, *e7, 0.0, 1.0, 0.0, 0.0),
        MAV.MAVLink_lav_threat_message(0, 3, 0, *e7, -50.0, 1.0, 0.0, 0.0),
        MAV.MAVLink_lav_threat_message(0, 4, 0, 91 * 10**7, e7[1], 500.0, 1.0, 0.0, 0.0),
        MAV.MAVLink_lav_threat_message(0, 5, 9, *e7, 500.0, 1.0, 0.0, 0.0),
    ])
    assert wait_until(lambda: sum(rig.bridge.snapshot().rejected.values()) >= 5, 2.0)
    after = rig.bridge.snapshot()
    assert after.rejected == {"non-finite field": 1, "radius out of range": 2, "latitude out of range": 1,
                              "unknown action": 1}
    assert rig.bridge.world.threats == ()
    assert after.cycles == before.cycles and rig.vehicle.mission() == mission


def test_infeasible_world_is_reported_and_nothing_unsafe_is_uploaded() -> None:
    with rig_context() as rig:
        rig.threat(1, *TARGET_EN, 4000.0)                # the target sits inside a threat
        assert wait_until(lambda: rig.bridge.snapshot().infeasible >= 1, 5.0)
        s = rig.bridge.snapshot()
        assert s.state == PlanState.INFEASIBLE
        good = rig.bridge.last_good
        if good is None:                                 # the threat came before any plan
            assert s.uploads_accepted == 0 and rig.vehicle.mission() == ()      # nothing was uploaded
        else:    # a loaded machine planned the route before the threat came: that plan alone is on the vehicle
            assert good.job.world.threat("lav:250:1") is None and good.mission is not None
            assert s.uploads_accepted == 1 and rig.holds(good.mission.items)
        rig.feed.remove(1)                               # the world becomes plannable again
        assert rig.wait_accepted(1)


def test_vehicle_link_lost_and_restored_resynchronises() -> None:
    with rig_context() as rig:
        assert rig.wait_accepted(1)
        port = rig.vehicle.port
        good = rig.bridge.last_good
        assert good is not None and good.mission is not None
        rig.vehicle.stop()                               # the vehicle goes away...
        assert wait_until(lambda: rig.bridge.snapshot().vehicle_lost, 10.0)
        # ...and comes back rebooted, with an empty mission, on the same port
        rig.vehicle = SitlVehicle(VehicleOptions(listen=f"udpin:127.0.0.1:{port}", home=HOME, speed_mps=30.0,
                                                 speedup=5.0)).start()
        assert wait_until(lambda: rig.bridge.snapshot().resyncs >= 1, 5.0)
        # the vehicle ends up flying the plan the bridge reports (another replan may follow the
        # resync: the rebooted vehicle is somewhere else)
        # (the mission check may restore the plan before the resync cycle ends: wait for that cycle)
        assert wait_until(lambda: any("link restored" in o.job.reasons for o in rig.bridge.snapshot().outcomes), 10.0)
        assert wait_until(lambda: (g := rig.bridge.last_good) is not None and g.mission is not None
                          and rig.holds(g.mission.items), 5.0)
        assert not rig.bridge.snapshot().vehicle_lost


def test_statustext_and_plan_status_reach_the_ground_station(rig: Rig) -> None:
    sub = rig.feed.link.subscribe()
    assert rig.wait_accepted(1)
    first = sub.wait(lambda m: m.get_type() == "LAV_PLAN_STATUS" and m.state == PlanState.ACTIVE, 5.0)
    # nothing in the way: the mission is home and the loiter at the target (the straight leg)
    assert first is not None and first.items == 2 and first.feasible == 1
    rig.threat(1, 15_000.0, 0.0, 3000.0)
    status = sub.wait(lambda m: m.get_type() == "LAV_PLAN_STATUS" and m.state == PlanState.ACTIVE, 5.0)
    assert status is not None and status.feasible == 1 and status.items > 2 and status.cost > 0
    texts, assembler = [], StatusTextAssembler()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and not any("ACCEPTED" in t for t in texts):
        m = sub.get(0.1)
        if m is not None and m.get_type() == "STATUSTEXT" and (text := assembler.add(m)) is not None:
            texts.append(text)
    accepted = [t for t in texts if "ACCEPTED" in t]
    assert accepted and accepted[0].startswith("replan ") and " threats, cost " in accepted[0]
    sub.close()

