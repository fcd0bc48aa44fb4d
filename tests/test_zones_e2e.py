"""Zones end to end over real UDP on 127.0.0.1: a ground station uploads an exclusion polygon and an
inclusion polygon to the SITL vehicle's geofence; the bridge reads the fence (ArduPilot announces
no fence change, so by the next mission check; PX4's MISSION_CURRENT.fence_id announces it, so at
once), plans round it, and the flown track never enters the no-fly polygon nor leaves the area.
The operator's ``lavlink zone add`` is planned round too, listed, and restored after a restart."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lavlink.mavlink.autopilot import PX4
from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_DO_SET_MODE
from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import TargetConfig
from lavlink.cli import main
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
)
from lavlink.mavlink.items import MissionItem, MissionType, deg_to_e7
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.plan.zones import Zone, route_blocked_by
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions
from tests.bridge_helpers import FRAME, HOME, geo, make_config, wait_until

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

TARGET = (14_000.0, 0.0)
BLOCK_EN = [(5000.0, -1500.0), (8000.0, -1500.0), (8000.0, 1500.0), (5000.0, 1500.0)]     # across the route
AREA_EN = [(-4000.0, -6000.0), (18_000.0, -6000.0), (18_000.0, 6000.0), (-4000.0, 6000.0)]


def polygon(command: int, points_en: list[tuple[float, float]], first_seq: int) -> list[MissionItem]:
    return [MissionItem(first_seq + i, command, deg_to_e7(lat), deg_to_e7(lon), 0.0, param1=float(len(points_en)),
                        frame=5, mission_type=MissionType.FENCE)
            for i, (lat, lon) in enumerate(geo(e, n) for e, n in points_en)]


def fence(block: list[tuple[float, float]]) -> list[MissionItem]:
    area = polygon(MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, AREA_EN, 0)
    return area + polygon(MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, block, len(area))


def planned_with(bridge: Bridge, key: str, vertex: tuple[float, float]) -> bool:
    good = bridge.last_good
    zone = good.job.world.zone(key) if good is not None else None
    return zone is not None and bool(np.allclose(zone.vertices[0], geo(*vertex), atol=1e-6)) and good.on_vehicle


def en_zones(block: list[tuple[float, float]], margin_m: float = 0.0) -> list[Zone]:
    return [Zone(1, tuple(AREA_EN), inclusion=True, margin=margin_m), Zone(2, tuple(block), margin=margin_m)]


def upload_fence(url: str, sysid: int, items: list[MissionItem]) -> MissionResult:
    """A ground station's fence upload, sent again (a few times) when PX4 answers ERROR: it refuses a
    count while it serves the bridge's download, as a real PX4 does, and an operator retries."""
    with MavLink(url, source_system=sysid) as gcs:
        for _ in range(5):
            result = MissionLink(gcs).upload(items, MissionType.FENCE).result
            if result is not MissionResult.ERROR:
                break
            time.sleep(0.3)       # back off; the bridge's download ends within its timeouts
    return result


def fly_round_a_moved_fence(autopilot: str, check_s: float, within_s: float,
                            speedup: float) -> tuple[np.ndarray, list[tuple[float, float]], str, str]:
    """The vehicle flies the bridge's plan round a fence polygon; a ground station moves the polygon
    onto the new route; returns the track flown from the moment the plan round the moved polygon is
    on the vehicle (until it passes the polygon, or gives up), the moved polygon and the vehicle's
    mode then and at the end."""
    config = make_config()
    config = replace(config, mission=replace(config.mission, check_interval_s=check_s))
    # a PX4 set to fly missions without a landing (its fixed-wing default demands one: test_bridge_px4)
    params = (("MIS_TKO_LAND_REQ", 0.0),) if autopilot == "px4" else ()
    with SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0, speedup=speedup, autopilot=autopilot,
                                    params=params)) as vehicle:
        assert upload_fence(vehicle.url, 254, fence(BLOCK_EN)) is MissionResult.ACCEPTED
        with Bridge(config, vehicle.url, "udpin:127.0.0.1:0", target=TargetConfig(*geo(*TARGET), 120.0, 300.0)) as bridge:
            # the first plan: connect, download mission and fence, plan (a few seconds; a starved machine more)
            assert wait_until(lambda: planned_with(bridge, "fence:1:4", BLOCK_EN[0]), 30.0), bridge.world.zones
            if autopilot == "px4":       # PX4 loiters until the operator hands it over to the mission
                with MavLink(vehicle.url, source_system=246) as gcs:
                    assert MissionLink(gcs, 1, 1).command(MAV_CMD_DO_SET_MODE, PX4.auto.set_mode_params).result \
                        is MissionResult.ACCEPTED
            # another ground station moves the no-fly polygon north, onto the new route
            moved = [(e + 1000.0, n + 1800.0) for e, n in BLOCK_EN]
            assert upload_fence(vehicle.url, 253, fence(moved)) is MissionResult.ACCEPTED
            started = time.monotonic()
            if not wait_until(lambda: planned_with(bridge, "fence:1:4", moved[0]), within_s + 5.0):
                # no plan round the moved polygon in time: at a high speed-up on a starved machine the
                # vehicle may be past it already (the caller flies again slower); at the last, a failure
                return np.empty((0, 2)), moved, f"no plan within {within_s + 5.0:g} s", vehicle.mode
            took = time.monotonic() - started
            if autopilot == "px4":           # announced by fence_id: no mission check is due for 600 s
                # about 1 s on a quiet machine (the goal is 2 s); a loaded CI machine gets slack, far
                # below the 600 s a bridge that ignored fence_id would take
                assert took <= 4 * within_s, took
            # fly on past the polygon
            track: list[np.ndarray] = []
            mode_then = vehicle.mode

            def flown() -> bool:
                lat, lon, _ = vehicle.position()
                track.append(np.array([float(c) for c in FRAME.to_enu(lat, lon)]))
                return track[-1][0] > 9_500.0

            # about 330 simulated seconds to fly there; give up after 900 (the vehicle went elsewhere:
            # a breach of the fence makes an ArduPlane return to launch)
            give_up_s = vehicle.sim_time_s + 900.0
            wait_until(lambda: flown() or vehicle.sim_time_s > give_up_s, 60.0, 0.02)
            mode = vehicle.mode
    return np.array(track), moved, mode_then, mode


@pytest.mark.parametrize("autopilot, check_s, within_s", [("ardupilot", 1.0, 8.0), ("px4", 600.0, 2.0)])
def test_a_fence_polygon_uploaded_by_a_gcs_is_planned_round_and_never_entered(autopilot: str, check_s: float,
                                                                               within_s: float) -> None:
    # Simulated time runs `speedup` times the wall clock whatever the machine's load, so a bridge
    # slowed down by a starved machine lets the vehicle fly on along the old route: at 80x a second
    # is 2.4 km, and the vehicle may already be at the polygon's new place when the plan round it
    # arrives (or past it, at the target, its mission complete). Then the flight is flown again at
    # 20x, where the same delay is a quarter of the way.
    for speedup in (80.0, 20.0):
        path, moved, mode_then, mode = fly_round_a_moved_fence(autopilot, check_s, within_s, speedup)
        on_its_way = mode_then == "auto" and len(path) > 0 and path[0][0] < 9_500.0
        if on_its_way and route_blocked_by(en_zones(moved, 500.0), path[:1]) is None:   # room to turn away
            break
    else:
        pytest.fail(f"the vehicle was not on its way clear of the moved polygon when the plan round it arrived, "
                    f"even at 20x: at {path[0] if len(path) else '-'} in {mode_then}")
    assert path[-1][0] > 9_500.0, (path[-1], mode)                        # it flew on past the polygon
    # the track never enters the polygon and never leaves the area, with room to spare
    assert route_blocked_by(en_zones(moved), path) is None
    assert route_blocked_by(en_zones(moved, 100.0), path) is None


def test_an_operator_zone_is_planned_round_listed_and_restored_after_a_restart(tmp_path: Path,
                                                                              capsys: pytest.CaptureFixture) -> None:
    config = make_config()
    config = replace(config, security=replace(config.security, state_dir=str(tmp_path)))
    target = TargetConfig(*geo(*TARGET), 120.0, 300.0)
    vertices = [f"{lat:.7f},{lon:.7f}" for lat, lon in (geo(e, n) for e, n in BLOCK_EN)]
    with SitlVehicle(VehicleOptions(home=HOME, speed_mps=30.0, speedup=5.0)) as vehicle:
        with Bridge(config, vehicle.url, "udpin:127.0.0.1:0", target=target) as bridge:
            assert wait_until(lambda: bridge.snapshot().uploads_accepted >= 1, 10.0)
            host, port = bridge.listen_link.local_address
            link = ["--connect", f"udpout:{host}:{port}", "--unsigned", "--timeout", "20"]
            assert main(["zone", "add", "7", *vertices, *link]) == 0
            out = capsys.readouterr().out
            assert "no-fly zone lav:255:7 (4 vertices) added" in out and "ACCEPTED the new plan" in out
            good = bridge.last_good
            assert good is not None and good.mission is not None and good.job.world.zone("lav:255:7") is not None
            route = np.vstack([[0.0, 0.0], [[float(c) for c in FRAME.to_enu(it.lat_deg, it.lon_deg)]
                                            for it in good.mission.items[1:]]])
            assert route_blocked_by([Zone(1, tuple(BLOCK_EN), margin=config.planner.margin_m * 0.99)], route) is None
            assert main(["zone", "add", "8", vertices[0], vertices[2], vertices[1], vertices[3], *link]) == 2   # crossing
            assert "self-intersecting" in capsys.readouterr().err
            assert main(["zone", "list", "--json", *link]) == 0
            assert '"key": "lav:255:7"' in capsys.readouterr().out
            # a GeoJSON polygon in `lavlink threat load` is a zone too
            ring = [[lon, lat] for lat, lon in (geo(e, n) for e, n in [(11_000, 3000), (12_000, 3000), (12_000, 4000)])]
            (tmp_path / "air.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [
                {"type": "Feature", "properties": {"id": 9}, "geometry": {"type": "Polygon", "coordinates": [ring]}}]}))
            assert main(["threat", "load", str(tmp_path / "air.geojson"), *link]) == 0
            assert bridge.world.zone("lav:255:9") is not None and "lav:255:9" in capsys.readouterr().out
        with Bridge(config, vehicle.url, "udpin:127.0.0.1:0", target=target) as bridge:
            assert bridge.world.zone("lav:255:7") is not None          # restored from state_dir
            host, port = bridge.listen_link.local_address
            assert main(["zone", "remove", "7", "--connect", f"udpout:{host}:{port}", "--unsigned", "--timeout", "20"]) == 0
            assert bridge.world.zone("lav:255:7") is None
