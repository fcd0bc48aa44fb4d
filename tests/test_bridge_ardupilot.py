"""The bridge against the ArduPilot profile of the SITL vehicle, over real UDP on 127.0.0.1: what
the real ArduPlane showed (non-INT frame codes on download, INVALID_SEQUENCE, its own 1 s
re-requests, in-place writes), at real-time pacing where the timing matters."""

from __future__ import annotations

import pytest

import time
from dataclasses import replace

import numpy as np

from lavlink.bridge.bridge import PlanState
from lavlink.bridge.triggers import point_ahead
from lavlink.mavlink.items import MissionItem, same_mission
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink_sim.lossy import CutAfter, DropNth, LossConfig, LossyProxy
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions
from tests.bridge_helpers import FRAME, HOME, make_config, rig_context, wait_until

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

MISSION_REQUEST, MISSION_ITEM_INT = 40, 73


def test_periodic_mission_checks_find_the_plan_intact_and_restore_nothing() -> None:
    """ArduPilot returns frame 3 where 6 was uploaded and 0 for home: the check compares by meaning."""
    cfg = make_config()
    cfg = replace(cfg, mission=replace(cfg.mission, check_interval_s=0.5))
    with rig_context(cfg, speedup=1.0) as rig:
        rig.threat(1, 12_000.0, 0.0, 2500.0)
        rig.threat(2, 21_000.0, -1500.0, 1500.0)
        assert wait_until(lambda: rig.bridge.snapshot().mission_checks >= 5, 15.0)
        snap = rig.bridge.snapshot()
        assert snap.mission_restores == 0 and snap.uploads_accepted >= 1
        good = rig.bridge.last_good
        assert good is not None and good.mission is not None and len(good.mission.items) > 2
        done = rig.bridge.missions.download()
        assert done.result is MissionResult.ACCEPTED and {it.frame for it in done.items[1:]} == {3}
        assert done.items[0].frame == 0 and same_mission(done.items, good.mission.items, home_at_seq0=True)


def test_one_dropped_mission_request_still_ends_accepted_within_3_s() -> None:
    """At 1x ArduPilot re-requests after 1 s; an unasked resend of ours would have been NACKed."""
    lat, lon, _ = HOME
    plan = [MissionItem.waypoint(0, lat, lon, 0.0)] + [MissionItem.waypoint(i, lat + 0.001 * i, lon, 100.0)
                                                      for i in range(1, 21)]
    plan.append(MissionItem.loiter(21, lat + 0.03, lon, 100.0, 150.0))
    drop = DropNth(MISSION_REQUEST, 5)
    with SitlVehicle(VehicleOptions(speedup=1.0)) as vehicle, \
            LossyProxy(("127.0.0.1", vehicle.port), LossConfig(), seed=1, rules=[drop]) as proxy, \
            MavLink(proxy.url) as link:
        assert link.wait_heartbeat(5.0) == (1, 1)
        started = time.monotonic()
        done = MissionLink(link, 1, 1).upload(plan)
        took = time.monotonic() - started
        assert done.result is MissionResult.ACCEPTED and drop.dropped == 1
        assert took < 3.0, took
        assert same_mission(vehicle.mission(), plan, home_at_seq0=True) and vehicle.mission_complete()


def _distance_to_active(rig) -> float:
    good = rig.bridge.last_good
    seq = rig.vehicle.current_seq()
    item = next(it for it in good.mission.items if it.seq == seq)
    return float(np.hypot(*(FRAME.point_en(item.lat_deg, item.lon_deg) - rig.vehicle_en())))


def test_a_link_cut_mid_upload_never_leaves_the_vehicle_flying_a_partial_mission() -> None:
    """The vehicle is a few seconds from the end of its item when a replan starts and the link drops
    after two items: the bridge held it in LOITER for the write, so it never reads the half-written
    mission, and it says so."""
    cut = CutAfter(MISSION_ITEM_INT, 2, seconds=2.0)
    cfg = make_config(n=8)
    cfg = replace(cfg, fence=replace(cfg.fence, enabled=False),
                  mission=replace(cfg.mission, check_interval_s=0.0, retry_backoff_s=0.2, timeout_s=0.5))
    speedup = 6.0

    def via_proxy(vehicle: SitlVehicle) -> str:
        rig_proxy = LossyProxy(("127.0.0.1", vehicle.port), LossConfig(), seed=2, rules=[cut]).start()
        proxies.append(rig_proxy)
        return rig_proxy.url

    proxies: list[LossyProxy] = []
    try:
        with rig_context(cfg, target_en=(6_000.0, 0.0), speedup=speedup, vehicle_url=via_proxy) as rig:
            rig.threat(1, 2_000.0, 0.0, 500.0)             # a detour: the plan has waypoints
            assert wait_until(lambda: (g := rig.bridge.last_good) is not None and g.mission is not None
                              and len(g.mission.items) > 3 and g.job.world.threat("lav:250:1") is not None, 20.0)
            first = rig.bridge.last_good
            assert first is not None
            # wait until the vehicle is ~10 s of simulated flight from the end of its item
            assert wait_until(lambda: rig.vehicle.current_seq() >= 1 and _distance_to_active(rig) < 400.0, 30.0)
            text = rig.feed.link.subscribe()
            cut.arm()
            route = np.vstack([rig.vehicle_en(), rig.route_en(first.mission.items)])
            e, n = point_ahead(route, rig.vehicle_en(), 2_500.0)     # on the route, past the current item
            rig.threat(2, float(e), float(n), 300.0)
            assert wait_until(lambda: (g := rig.bridge.last_good) is not None and g.job.world.threat("lav:250:2")
                              is not None and g.state == PlanState.ACTIVE, 30.0), "no plan after the cut"
            assert cut.over                                  # the cut really happened during the upload
            good = rig.bridge.last_good
            assert rig.holds(good.mission.items) and rig.vehicle.mode == "auto"
            assert "LOITER" in good.note
            spans = rig.vehicle.partial_spans()
            assert max((b - a for a, b in spans), default=0.0) <= 3.0, spans
            assert text.wait(lambda m: m.get_type() == "STATUSTEXT" and "LOITER" in str(m.text), 3.0)
            text.close()
    finally:
        for proxy in proxies:
            proxy.stop()


def test_failed_uploads_leave_the_vehicle_held_and_reported_then_resumed() -> None:
    """Another GCS's stalled upload keeps ArduPilot receiving: every upload of ours is DENIED. When
    the attempts run out the bridge holds the vehicle and reports HOLDING; once ArduPilot gives the
    stalled upload up (8 s of its time), the next cycle uploads and resumes AUTO."""
    cfg = make_config(n=8)
    cfg = replace(cfg, fence=replace(cfg.fence, enabled=False),
                  mission=replace(cfg.mission, check_interval_s=0.0, upload_retries=1, retry_backoff_s=0.1))
    with rig_context(cfg, speedup=4.0) as rig:
        assert rig.wait_accepted(1, 10.0)
        status = rig.feed.link.subscribe()
        with MavLink(rig.vehicle.url, source_system=42, source_component=190) as other:
            assert other.wait_heartbeat(3.0, system=1)
            other.send(other.mav.MAVLink_mission_count_message(1, 1, 5, 0))     # and never answers
            assert rig.vehicle.wait_for(lambda v: v.server.uploading(), 2.0)
            rig.threat(1, 12_000.0, 0.0, 2500.0)
            assert wait_until(lambda: rig.bridge.snapshot().holds >= 1, 10.0)
        assert rig.vehicle.mode == "hold"
        held = status.wait(lambda m: m.get_type() == "LAV_PLAN_STATUS" and m.state == PlanState.HOLDING, 3.0)
        assert held is not None
        assert status.wait(lambda m: m.get_type() == "STATUSTEXT" and "LOITER" in str(m.text), 3.0)
        # ArduPilot abandons the stalled upload; a later cycle gets through and resumes AUTO
        assert wait_until(lambda: (g := rig.bridge.last_good) is not None and g.job.world.threat("lav:250:1")
                          is not None and g.state == PlanState.ACTIVE, 15.0)
        assert rig.vehicle.wait_for(lambda v: v.mode == "auto", 3.0)
        assert rig.holds(rig.bridge.last_good.mission.items) and rig.vehicle.mission_complete()
        status.close()
