"""The vehicle's geofence exclusion circles become threats the bridge plans around."""

from __future__ import annotations

import pytest

from dataclasses import replace

import numpy as np

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import TargetConfig
from lavlink.bridge.triggers import distance_to_polyline
from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
from lavlink.mavlink.items import MissionItem, MissionType, deg_to_e7
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions
from tests.bridge_helpers import FRAME, HOME, geo
from tests.bridge_helpers import make_config, wait_until

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes


def test_fence_exclusion_circle_is_avoided() -> None:
    centre = geo(15_000.0, 0.0)                       # right on the straight line to the target
    fence = [MissionItem(0, MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, deg_to_e7(centre[0]), deg_to_e7(centre[1]),
                         param1=2500.0, frame=5, mission_type=MissionType.FENCE)]
    with SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0, speedup=5.0)) as vehicle:
        with MavLink(vehicle.url) as gcs:
            assert MissionLink(gcs).upload(fence, MissionType.FENCE).result is MissionResult.ACCEPTED
        assert len(vehicle.mission(MissionType.FENCE)) == 1
        config = make_config()
        config = replace(config, fence=replace(config.fence, enabled=True))
        target = TargetConfig(*geo(30_000.0, 0.0), 120.0, 300.0)
        with Bridge(config, vehicle.url, "udpin:127.0.0.1:0", target=target) as bridge:
            assert wait_until(lambda: bridge.world.threat("fence:1:0") is not None, 5.0)
            assert wait_until(lambda: (g := bridge.last_good) is not None
                              and g.job.world.threat("fence:1:0") is not None, 5.0)
            good = bridge.last_good
            assert good is not None and good.mission is not None
            route = np.array([[float(c) for c in FRAME.to_enu(it.lat_deg, it.lon_deg)]
                              for it in good.mission.items if it.seq > 0])
            centre_en = np.array([float(c) for c in FRAME.to_enu(*centre)])
            assert distance_to_polyline(centre_en, route) >= 2500.0


def test_a_changed_fence_is_read_again_and_planned_around() -> None:
    first = geo(15_000.0, 0.0)
    second = geo(22_000.0, -1500.0)

    def circle(lat_lon: tuple[float, float], radius: float) -> list[MissionItem]:
        return [MissionItem(0, MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, deg_to_e7(lat_lon[0]), deg_to_e7(lat_lon[1]),
                            param1=radius, frame=5, mission_type=MissionType.FENCE)]

    with SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0, speedup=5.0)) as vehicle:
        with MavLink(vehicle.url) as gcs:
            assert MissionLink(gcs).upload(circle(first, 2000.0), MissionType.FENCE).result is MissionResult.ACCEPTED
        config = make_config()
        config = replace(config, mission=replace(config.mission, check_interval_s=1.0))
        target = TargetConfig(*geo(30_000.0, 0.0), 120.0, 300.0)
        with Bridge(config, vehicle.url, "udpin:127.0.0.1:0", target=target) as bridge:
            assert wait_until(lambda: (g := bridge.last_good) is not None
                              and g.job.world.threat("fence:1:0") is not None, 5.0)
            # another ground station moves the exclusion circle
            with MavLink(vehicle.url, source_system=254) as gcs:
                assert MissionLink(gcs).upload(circle(second, 3000.0), MissionType.FENCE).result \
                    is MissionResult.ACCEPTED
            def planned_with_the_new_fence() -> bool:
                good = bridge.last_good
                track = good.job.world.threat("fence:1:0") if good is not None else None
                return track is not None and track.radius_m == 3000.0

            assert wait_until(planned_with_the_new_fence, 10.0)
            good = bridge.last_good
            assert good is not None and good.mission is not None
            route = np.array([[float(c) for c in FRAME.to_enu(it.lat_deg, it.lon_deg)]
                              for it in good.mission.items if it.seq > 0])
            centre_en = np.array([float(c) for c in FRAME.to_enu(*second)])
            assert distance_to_polyline(centre_en, route) >= 3000.0
