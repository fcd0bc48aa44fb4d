"""fence.mirror: the threat picture as exclusion circles in the vehicle's geofence, beside
the operator's own fence, never read back as threats, and the operator's fence restored at stop."""

from __future__ import annotations

import pytest

from dataclasses import replace

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import TargetConfig
from lavlink.bridge.fence_mirror import Circle, mirror_fence, strip_own, strip_own_tracks
from lavlink.bridge.ingest import fence_threats
from lavlink.bridge.world import ThreatTrack, ThreatUpsert, VehicleFix, VehicleState, World, apply
from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
from lavlink.mavlink.items import MissionItem, MissionType, deg_to_e7
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions
from tests.bridge_helpers import HOME, geo, make_config, wait_until

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

EXCLUSION = MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION


def circle(seq: int, lat_lon: tuple[float, float], radius: float) -> MissionItem:
    return MissionItem(seq, EXCLUSION, deg_to_e7(lat_lon[0]), deg_to_e7(lat_lon[1]), param1=radius, frame=5,
                       mission_type=MissionType.FENCE)


def test_the_mirror_keeps_the_operators_items_first_and_skips_threats_around_the_vehicle() -> None:
    operator = (circle(0, geo(-20_000.0, 0.0), 1000.0),)
    w = apply(World(), VehicleFix(VehicleState(*geo(0.0, 0.0), 100.0, 0.0, 0.0, 0.0)))
    w = apply(w, ThreatUpsert(ThreatTrack("lav:255:1", "lav", *geo(10_000.0, 0.0), 2000.0)))
    w = apply(w, ThreatUpsert(ThreatTrack("lav:255:2", "lav", *geo(300.0, 0.0), 500.0)))     # holds the vehicle
    w = apply(w, ThreatUpsert(ThreatTrack("fence:1:0", "fence", *geo(-20_000.0, 0.0), 1000.0)))
    fence = mirror_fence(operator, w, 700)
    assert fence.items[0] == operator[0] and len(fence.items) == 2 and fence.skipped == ("lav:255:2",)
    assert fence.items[1].command == EXCLUSION and fence.items[1].param1 == 2000.0 and fence.items[1].seq == 1
    # read back, the mirror's circle is not a threat; the operator's is
    assert strip_own(fence.items, fence.circles) == operator
    tracks = strip_own_tracks(fence_threats(fence.items, 50_000.0, owner=1), fence.circles).tracks
    assert [t.key for t in tracks] == ["fence:1:0"]
    assert mirror_fence(operator, w, 1).items == operator                   # the limit never drops theirs
    assert Circle(1, 2, 100.0).matches(1, 2, 100.3) and not Circle(1, 2, 100.0).matches(1, 3, 100.0)


def test_threats_go_into_the_vehicles_fence_and_the_operators_fence_comes_back_at_stop() -> None:
    operator = [circle(0, geo(25_000.0, -15_000.0), 1500.0)]
    with SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0, speedup=5.0)) as vehicle:
        with MavLink(vehicle.url) as gcs:
            assert MissionLink(gcs).upload(operator, MissionType.FENCE).result is MissionResult.ACCEPTED
        base = make_config()
        config = replace(base, fence=replace(base.fence, mirror=True),
                         mission=replace(base.mission, check_interval_s=1.0))
        target = TargetConfig(*geo(30_000.0, 0.0), 120.0, 300.0)
        with Bridge(config, vehicle.url, "udpin:127.0.0.1:0", target=target) as bridge:
            from lavlink_sim.feed import ThreatFeed

            host, port = bridge.listen_link.local_address
            with ThreatFeed(f"udpout:{host}:{port}") as feed:
                assert wait_until(lambda: bridge.world.threat("fence:1:0") is not None, 5.0)
                feed.threat(1, *geo(10_000.0, 0.0), 2000.0)

                def mirrored() -> bool:
                    fence = vehicle.mission(MissionType.FENCE)
                    return len(fence) == 2 and fence[1].param1 == 2000.0

                assert wait_until(mirrored, 10.0), vehicle.mission(MissionType.FENCE)
                assert vehicle.mission(MissionType.FENCE)[0].lat_e7 == operator[0].lat_e7
                # the bridge reads its fence again every second: its own circle never becomes a threat
                checks = bridge.snapshot().mission_checks
                assert wait_until(lambda: bridge.desk.mirror.uploads >= 1 and
                                  bridge.snapshot().mission_checks >= checks + 1, 10.0)
                assert sorted(t.key for t in bridge.world.threats) == ["fence:1:0", "lav:250:1"]
                feed.remove(1)
                assert wait_until(lambda: len(vehicle.mission(MissionType.FENCE)) == 1, 10.0)
                feed.threat(2, *geo(12_000.0, 1000.0), 1000.0)
                assert wait_until(lambda: len(vehicle.mission(MissionType.FENCE)) == 2, 10.0)
        fence = vehicle.mission(MissionType.FENCE)
        assert len(fence) == 1 and (fence[0].lat_e7, fence[0].param1) == (operator[0].lat_e7, 1500.0)
