"""Zones in the bridge, without sockets: every source (the downloaded geofence, LAV_ZONE parts, a
GeoJSON file), their validation, the planning problem (a target inside refused, a vehicle inside
led out), every leg of the mission checked against the polygons, persistence and the triggers."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.core import Job, job_mission, plan_job
from lavlink.bridge.ingest import Ingestor, Rejected, fence_update
from lavlink.bridge.persist import WorldFile
from lavlink.bridge.problem import build_problem, route_clear, route_en_m, start_en_m
from lavlink.bridge.triggers import PlanBasis, replan_reasons
from lavlink.bridge.world import (
    HeartbeatSeen,
    HomeSet,
    TargetSet,
    Target,
    VehicleFix,
    VehicleState,
    World,
    ZonePartHeld,
    ZoneTrack,
    ZoneUpsert,
    apply,
)
from lavlink.bridge.zone_desk import zone_items
from lavlink.bridge.zones import fence_changed, fence_id_of, planned_zones
from lavlink.foundations.settings import ConfigError
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV_CMD_NAV_FENCE_RETURN_POINT,
)
from lavlink.mavlink.items import MissionItem, MissionType, deg_to_e7
from lavlink.operator.files import load_threats
from lavlink.operator.zone_files import load_zones
from lavlink.operator.zone_protocol import ADD, ZoneCommand
from lavlink.plan.zones import route_blocked_by
from tests.bridge_helpers import FRAME, MAV, geo, wire

CONFIG = BridgeConfig()
UNIT = CONFIG.planner.unit_m


def square(e: float, n: float, half: float) -> list[tuple[float, float]]:
    return [geo(e - half, n - half), geo(e + half, n - half), geo(e + half, n + half), geo(e - half, n + half)]


def fence_items(*runs: tuple[int, list[tuple[float, float]], float]) -> list[MissionItem]:
    """Fence items: for each (command, points, param) a run (a polygon) or one item (circle, return)."""
    out: list[MissionItem] = []
    for command, points, param in runs:
        polygon = command in (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION)
        for lat, lon in points:
            out.append(MissionItem(len(out), command, deg_to_e7(lat), deg_to_e7(lon), 0.0,
                                   param1=float(len(points)) if polygon and not param else param, frame=5,
                                   mission_type=MissionType.FENCE))
    return out


def flying(world: World, e: float = 0.0, n: float = 0.0) -> World:
    """Home, the vehicle at (e, n) flying east at 30 m/s, an ArduPilot heartbeat and a target 30 km east."""
    world = apply(world, HomeSet(FRAME))
    lat, lon = geo(e, n)
    world = apply(world, VehicleFix(VehicleState(lat, lon, 120.0, 0.0, 30.0, 0.0)))
    world = apply(world, HeartbeatSeen(0.0, MAV_AUTOPILOT_ARDUPILOTMEGA, 10))
    return apply(world, TargetSet(Target(*geo(30_000.0, 0.0), 120.0, 300.0)))


AREA = [geo(-3000, -8000), geo(33_000, -8000), geo(33_000, 8000), geo(17_000, 8000), geo(17_000, 2500),
        geo(13_000, 2500), geo(13_000, 8000), geo(-3000, 8000)]      # a notch from the north at 13-17 km
BLOCK = square(9000, -1500, 1800)                                         # on the route, south of it


def zoned_world() -> World:
    fence = fence_items((MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, AREA, 0),
                        (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, BLOCK, 0),
                        (MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, [geo(22_000, -1000)], 1500.0),
                        (MAV_CMD_NAV_FENCE_RETURN_POINT, [geo(0, 0)], 0.0))
    world = flying(World())
    return apply(world, fence_update(fence, world, CONFIG))


def test_the_fence_gives_its_polygons_its_inclusion_circle_and_its_exclusion_circles() -> None:
    world = zoned_world()
    assert [(z.key, z.inclusion, len(z.vertices)) for z in world.zones] == [("fence:0:0", True, 8), ("fence:0:8", False, 4)]
    assert [t.key for t in world.threats] == ["fence:0:12"]              # the exclusion circle stays a threat
    circle = fence_items((MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, [geo(10_000, 0)], 40_000.0))
    (area,), refused = fence_update(circle, world, CONFIG).zones, []
    assert area.inclusion and area.radius_m == 40_000.0 and not refused


@pytest.mark.parametrize("points, param, phrase", [
    ([geo(0, 0), geo(1000, 1000), geo(1000, 0), geo(0, 1000)], 0, "self-intersecting"),
    ([geo(0, 0), geo(1000, 0)], 0, "a polygon of 2 vertices"),
    ([geo(0, 0), geo(1000, 0), geo(0, 1000)], 5, "a polygon of 5 vertices"),
    ([geo(0, 0), geo(900_000, 0), geo(0, 1000)], 0, "beyond the planning area"),
])
def test_a_bad_fence_polygon_is_one_line_and_changes_nothing_else(points: list, param: float, phrase: str,
                                                                 caplog: pytest.LogCaptureFixture) -> None:
    bad = fence_items((MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, points, param))
    good = fence_items((MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, BLOCK, 0))
    items = [replace(it, seq=i) for i, it in enumerate(bad + good)]
    world = flying(World())
    with caplog.at_level("WARNING"):
        zones = fence_update(items, world, CONFIG).zones
    assert [len(z.vertices) for z in zones] == [4]
    lines = [r.getMessage() for r in caplog.records if phrase in r.getMessage()]
    assert len(lines) == 1 and "\n" not in lines[0], [r.getMessage() for r in caplog.records]


def test_a_second_operating_area_is_refused_and_named(caplog: pytest.LogCaptureFixture) -> None:
    items = fence_items((MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, AREA, 0),
                        (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, square(0, 0, 20_000), 0))
    with caplog.at_level("WARNING"):
        zones = fence_update(items, flying(World()), CONFIG).zones
    assert [z.key for z in zones] == ["fence:0:0"]
    assert any("a second operating area" in r.getMessage() and "fence:0:0" in r.getMessage() for r in caplog.records)


def zone_parts(zid: int, points: list[tuple[float, float]], kind: int = 0, src: tuple[int, int] = (250, 190)) -> list:
    return [wire(m, src) for m in ZoneCommand(ADD, zid, kind == 1, tuple(points)).messages(MAV)]


def test_lav_zone_parts_are_assembled_in_any_order_and_twice() -> None:
    ing = Ingestor(CONFIG)
    world = flying(World())
    points = [geo(9000 + 2000 * math.cos(a), 2000 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 40, endpoint=False)]
    parts = zone_parts(7, points)
    assert len(parts) == 3
    outcomes = [ing.ingest(p, world, 0.0) for p in (parts[2], parts[0], parts[2])]
    assert all(isinstance(o, ZonePartHeld) for o in outcomes) and outcomes[-1].have == 24
    done = ing.ingest(parts[1], world, 0.1)
    assert isinstance(done, ZoneUpsert) and done.zone.key == "lav:250:7" and len(done.zone.vertices) == 40
    assert done.zone.vertices[5] == pytest.approx(points[5], abs=1e-7)


@pytest.mark.parametrize("points, phrase", [
    ([geo(0, 0), geo(1000, 1000), geo(1000, 0), geo(0, 1000)], "self-intersecting"),
    ([geo(0, 0), geo(1000, 0)], "2 vertices"),
    ([geo(0, 0), geo(900_000, 0), geo(0, 1000)], "beyond the planning area"),
    ([geo(math.cos(a) * 500, math.sin(a) * 500) for a in np.linspace(0, 6.2, 120)], "at most 100"),
])
def test_bad_lav_zones_are_rejected_with_the_reason_and_change_nothing(points: list, phrase: str) -> None:
    ing = Ingestor(CONFIG)
    world = flying(World())
    outcomes = [ing.ingest(p, world, 0.0) for p in zone_parts(3, points)]
    assert isinstance(outcomes[-1], Rejected) and phrase in outcomes[-1].reason, outcomes[-1]
    assert ing.rejected


def test_nan_is_refused_on_the_wire_and_in_files(tmp_path: Path) -> None:
    circle = MAV.MAVLink_lav_zone_message(5, 0, 2, 1, 0, 1, [deg_to_e7(47.4)] + [0] * 15, [deg_to_e7(8.5)] + [0] * 15,
                                          float("nan"))
    out = Ingestor(CONFIG).ingest(wire(circle), flying(World()), 0.0)
    assert isinstance(out, Rejected) and out.reason == "radius out of range"
    path = tmp_path / "nan.geojson"      # vertices travel as integers: a NaN one can only come from a file
    path.write_text('{"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": {"type": "Polygon", '
                    '"coordinates": [[[8.6, 47.4], [NaN, 47.4], [8.6, 47.5]]]}}]}')
    with pytest.raises(ConfigError) as err:
        load_zones(path)
    assert "finite" in str(err.value) and "features[0]" in str(err.value)


def test_a_target_inside_a_zone_is_refused_with_the_reason() -> None:
    world = apply(zoned_world(), TargetSet(Target(*geo(9000, -1500), 120.0, 300.0)))
    problem = build_problem(world, CONFIG, 0.0)
    assert isinstance(problem, str) and "inside the no-fly zone fence:0:8" in problem
    outside = apply(zoned_world(), TargetSet(Target(*geo(15_000, 6000), 120.0, 300.0)))   # in the notch
    assert "outside the operating area" in build_problem(outside, CONFIG, 0.0)


def test_a_vehicle_inside_a_zone_is_led_out_the_shortest_way() -> None:
    world = zoned_world()
    inside = apply(world, VehicleFix(VehicleState(*geo(9000, -2900), 120.0, 0.0, 30.0, 0.0)))   # 400 m from the south edge
    problem = build_problem(inside, CONFIG, 0.0)
    assert not isinstance(problem, str) and problem.escaping
    out = np.asarray(problem.scenario.start) * UNIT
    here = np.array(FRAME.to_enu(*geo(9000, -2900)), dtype=float)
    # out over the nearest edge: 650 m south (400 m, then the margin), or at most 25 % longer
    assert out[1] < -3300 - 250 and float(np.hypot(*(out - here))) <= 1.25 * 650 + 5, out
    assert route_blocked_by(problem.scenario.zones, np.asarray(problem.scenario.start)[None]) is None


def test_every_leg_of_the_simplified_mission_keeps_out_of_the_zones_and_in_the_area() -> None:
    world = zoned_world()
    job = Job(1, world, ("initial",), 0.0)
    problem, result = plan_job(job, CONFIG, 0.0)
    assert not isinstance(problem, str) and result is not None and result.feasible
    zones, _ = planned_zones(world, FRAME, UNIT, CONFIG.planner.margin_m, 500e3)
    assert len(zones) == 2 and problem.scenario.zones == zones
    mission = job_mission(job, problem, result, CONFIG)
    route = np.vstack([start_en_m(problem), mission.route_en_m])
    assert route_clear(problem, route)
    assert route_blocked_by(zones, route / UNIT) is None            # leg by leg, not only the waypoints
    straight = np.vstack([start_en_m(problem), route_en_m(problem, result)[-1:]])
    assert not route_clear(problem, straight)                          # the straight line crosses the block


def test_zones_persist_in_the_state_dir_and_the_fence_is_not_kept(tmp_path: Path) -> None:
    world = apply(zoned_world(), ZoneUpsert(ZoneTrack("lav:250:7", "lav", vertices=tuple(BLOCK))))
    file = WorldFile(tmp_path / "world.json")
    file.save(world, {}, 10.0, 1000.0)
    restored = file.load(0.0, 1100.0, 10.0, 64)
    assert restored is not None and [z.key for z in restored.zones] == ["lav:250:7"]
    assert restored.zones[0].vertices == tuple(BLOCK)
    data = json.loads((tmp_path / "world.json").read_text())
    data["zones"][0]["vertices"][1][0] = None
    (tmp_path / "world.json").write_text(json.dumps(data))
    assert file.load(0.0, 1100.0, 10.0, 64) is None                    # a damaged file is not used


def test_a_zone_change_replans_and_an_unchanged_fence_does_not() -> None:
    world = zoned_world()
    basis = PlanBasis(home=FRAME, target=world.target, threats=world.threats,
                      route_en_m=np.array([[0.0, 0.0], [30_000.0, 0.0]]), zones=world.zones)
    assert replan_reasons(basis, world, CONFIG, 0.0) == []
    fence = fence_items((MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, AREA, 0),
                        (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, BLOCK, 0),
                        (MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, [geo(22_000, -1000)], 1500.0),
                        (MAV_CMD_NAV_FENCE_RETURN_POINT, [geo(0, 0)], 0.0))
    again = apply(world, fence_update(fence, world, CONFIG))       # the same fence read again
    assert again.version == world.version and replan_reasons(basis, again, CONFIG, 0.0) == []
    moved = apply(world, ZoneUpsert(ZoneTrack("lav:1:1", "lav", vertices=tuple(square(20_000, 0, 500)))))
    assert "zones changed" in replan_reasons(basis, moved, CONFIG, 0.0)


def test_fence_id_announcements_are_read_from_the_payload() -> None:
    from lavlink_sim.vehicle import MissionCurrentWithIds

    msg = wire(MissionCurrentWithIds(1, 4, 2, 1, 11, 0xCAFE, 0), (1, 1))
    assert fence_id_of(msg) == 0xCAFE
    assert fence_id_of(wire(MAV.MAVLink_mission_current_message(1, 4, 2, 1), (1, 1))) == 0
    before = World(fence_id=0)
    assert fence_changed(before, replace(before, fence_id=0xCAFE))
    assert not fence_changed(replace(before, fence_id=0xCAFE), replace(before, fence_id=0xCAFE))
    assert apply(World(), Ingestor(CONFIG).ingest(msg, World(), 0.0)).fence_id == 0xCAFE


def test_the_zone_picture_answers_in_parts_of_sixteen() -> None:
    world = apply(zoned_world(), ZoneUpsert(ZoneTrack("lav:250:7", "lav", vertices=tuple(AREA * 3))))
    items = zone_items(world, (255, 190), 9)
    assert [(i.zone_id, i.first, i.points) for i in items] == [(7, 0, 16), (7, 16, 8), (0, 0, 8), (8, 0, 4)]
    assert all(i.count == 4 for i in items) and zone_items(World(), (1, 1), 1)[0].count == 0


GEOJSON = {"type": "FeatureCollection", "features": [
    {"type": "Feature", "geometry": {"type": "Point", "coordinates": [8.6, 47.4]}, "properties": {"radius_m": 500}},
    {"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [[[8.60, 47.40], [8.62, 47.40], [8.62, 47.41],
                                                                          [8.60, 47.40]]]},
     "properties": {"id": 5}},
    {"type": "Feature", "geometry": {"type": "MultiPolygon", "coordinates": [
        [[[8.5, 47.3], [8.7, 47.3], [8.7, 47.5], [8.5, 47.5], [8.5, 47.3]]]]}, "properties": {"kind": "inclusion"}},
]}


def test_geojson_polygons_are_zones_in_threat_load_and_zone_load(tmp_path: Path) -> None:
    path = tmp_path / "airspace.geojson"
    path.write_text(json.dumps(GEOJSON))
    loaded = load_threats(path)
    zones = [c for c in loaded if isinstance(c, ZoneCommand)]
    assert len(loaded) == 3 and [(z.zone_id, z.inclusion, len(z.vertices)) for z in zones] == [(5, False, 3), (2, True, 4)]
    assert zones[0].vertices[1] == (47.40, 8.62)                     # GeoJSON's [lon, lat]
    assert load_zones(path) == zones
    holes = json.loads(json.dumps(GEOJSON))
    holes["features"][1]["geometry"]["coordinates"].append([[8.61, 47.401], [8.611, 47.401], [8.611, 47.402]])
    path.write_text(json.dumps(holes))
    with pytest.raises(ConfigError) as err:
        load_zones(path)
    assert "features[1]" in str(err.value) and "holes" in str(err.value) and "\n" not in str(err.value)
