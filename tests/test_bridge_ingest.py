"""Ingestion, the world model, the planning problem and the replanning triggers (no sockets)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lavlink.bridge.config import BridgeConfig, load_bridge_config, parse_bridge_config
from lavlink.bridge.core import vehicle_autopilot
from lavlink.bridge.ingest import Ingestor, Rejected, fence_threats
from lavlink.bridge.problem import build_problem, predicted_en
from lavlink.bridge.triggers import PlanBasis, replan_reasons
from lavlink.bridge.world import (
    HomeSet,
    TargetSet,
    ThreatsClear,
    ThreatTrack,
    ThreatUpsert,
    World,
    apply,
    expire,
)
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.autopilot import ARDUPILOT
from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
from lavlink.mavlink.items import MissionItem, MissionType, deg_to_e7
from lavlink.mission.route import mission_from_route
from lavlink.foundations.settings import ConfigError
from tests.bridge_helpers import FRAME, MAV, adsb, geo, home_position, position, target, threat, wire
from tests.conftest import CONFIGS




def feed(ingestor: Ingestor, world: World, *msgs: object, now: float = 0.0) -> World:
    for m in msgs:
        out = ingestor.ingest(m, world, now)
        if out is not None and not isinstance(out, Rejected):
            world = apply(world, out)
    return world


@pytest.mark.parametrize("msg, reason", [
    (threat(1, 47.5, 8.6, float("nan")), "non-finite field"),
    (threat(1, 47.5, 8.6, -5.0), "radius out of range"),
    (threat(1, 47.5, 8.6, 0.0), "radius out of range"),
    (threat(1, 47.5, 8.6, 1e9), "radius out of range"),
    (threat(1, 0.0, 8.6, 100.0, lat_e7=95 * 10**7), "latitude out of range"),
    (threat(1, 47.5, 8.6, 100.0, action=7), "unknown action"),
    (threat(1, 47.5, 8.6, 100.0, degree=float("inf")), "non-finite field"),
    (threat(1, 47.5, 8.6, 100.0, degree=0.0), "degree out of range"),
    (threat(1, 47.5, 8.6, 100.0, vn=5000.0), "speed out of range"),
    (target(47.5, 8.6, alt=float("nan")), "non-finite field"),
    (adsb(1, 47.5, 8.6, flags=8), "adsb coordinates not valid"),
    (adsb(1, 47.5, 8.6, tslc=60), "adsb track stale"),
])
def test_bad_messages_are_rejected_counted_and_change_nothing(msg: object, reason: str) -> None:
    ing = Ingestor(BridgeConfig())
    world = apply(World(), ThreatUpsert(ThreatTrack("lav:250:1", "lav", 47.4, 8.5, 100.0)))
    out = ing.ingest(msg, world, 0.0)
    assert isinstance(out, Rejected) and out.reason == reason
    assert ing.rejected[reason] == 1 and sum(ing.accepted.values()) == 0


def test_threat_lifecycle_and_keys_per_sender() -> None:
    ing = Ingestor(BridgeConfig())
    w = feed(ing, World(), threat(1, 47.5, 8.6, 1000.0), threat(1, 47.5, 8.6, 1000.0, src=(251, 190)),
             threat(2, 47.6, 8.7, 2000.0, degree=2.0, vn=3.0, ve=-4.0))
    assert [t.key for t in w.threats] == ["lav:250:1", "lav:250:2", "lav:251:1"]
    t2 = w.threat("lav:250:2")
    assert t2 is not None and (t2.radius_m, t2.degree, t2.vel_north_mps, t2.vel_east_mps) == (2000, 2, 3, -4)
    v = w.version
    w = feed(ing, w, threat(1, 47.5, 8.6, 1000.0))          # the same again: no change
    assert w.version == v
    w = feed(ing, w, threat(2, 0, 0, 0, action=1))           # remove
    assert w.threat("lav:250:2") is None and w.version == v + 1
    w = feed(ing, w, threat(0, 0, 0, 0, action=2))           # clear all: this sender's threats only
    assert [t.key for t in w.threats] == ["lav:251:1"]
    w = feed(ing, w, threat(0, 0, 0, 0, action=2, src=(251, 190)))
    assert w.threats == ()


def test_threat_count_limit() -> None:
    cfg = replace(BridgeConfig(), threats=replace(BridgeConfig().threats, max_count=3))
    ing = Ingestor(cfg)
    w = feed(ing, World(), *(threat(i, 47.5, 8.6, 100.0) for i in range(5)))
    assert len(w.threats) == 3 and ing.rejected["too many threats"] == 2
    w = feed(ing, w, threat(0, 47.6, 8.6, 100.0))            # updating a known one is fine
    assert w.threat("lav:250:0").lat_deg == pytest.approx(47.6)  # type: ignore[union-attr]


def test_vehicle_messages_only_from_the_vehicle() -> None:
    ing = Ingestor(BridgeConfig())
    w = feed(ing, World(), position(47.4, 8.5, src=(7, 1)), home_position(src=(7, 1)))
    assert w.vehicle is None and w.home is None
    w = feed(ing, w, position(47.4, 8.5, vn=10, ve=-20), home_position(), now=3.0)
    assert w.vehicle is not None and w.vehicle.vel_north_mps == 10 and w.vehicle.stamp_s == 3.0
    assert w.home == FRAME


def test_adsb_tracks_become_moving_threats_and_expire() -> None:
    ing = Ingestor(BridgeConfig())
    w = feed(ing, World(), adsb(0xABC123, 47.5, 8.6, heading_deg=90.0, speed_mps=50.0), now=10.0)
    t = w.threat("adsb:ABC123")
    assert t is not None and t.radius_m == 1500.0 and t.moving
    assert t.vel_east_mps == pytest.approx(50.0) and abs(t.vel_north_mps) < 1e-9
    # velocity flag not set: position only
    w = feed(ing, w, adsb(0xABC124, 47.5, 8.6, flags=1), now=10.0)
    assert not w.threat("adsb:ABC124").moving  # type: ignore[union-attr]
    assert len(expire(w, 15.0, 10.0).threats) == 2
    assert expire(w, 25.0, 10.0).threats == ()


def test_fence_exclusion_circles_become_threats() -> None:
    items = [MissionItem(0, MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, deg_to_e7(47.5), deg_to_e7(8.6), param1=800.0,
                         frame=5, mission_type=MissionType.FENCE),
             MissionItem(1, 5003, deg_to_e7(47.5), deg_to_e7(8.6), param1=900.0, frame=5,
                         mission_type=MissionType.FENCE),
             MissionItem(2, MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, deg_to_e7(47.6), deg_to_e7(8.6), param1=-1.0,
                         frame=5, mission_type=MissionType.FENCE)]
    fence = fence_threats(items, 50_000.0)
    assert fence_threats(items, 50_000.0) == fence            # downloaded again: the same world
    assert [t.key for t in fence.tracks] == ["fence:0:0"] and fence.tracks[0].radius_m == 800.0
    w = apply(apply(World(), ThreatUpsert(ThreatTrack("lav:1:1", "lav", 47.4, 8.5, 10.0))), fence)
    assert {t.source for t in w.threats} == {"lav", "fence"}
    assert apply(w, ThreatsClear("lav")).threats == fence.tracks


def world_with(threats: list[ThreatTrack], vehicle_en: tuple[float, float] = (0.0, 0.0)) -> World:
    ing = Ingestor(BridgeConfig())
    w = feed(ing, World(), home_position(), position(*geo(*vehicle_en), vn=0.0, ve=30.0))
    w = apply(w, TargetSet(target_at(100_000.0, 0.0)))
    for t in threats:
        w = apply(w, ThreatUpsert(t))
    return w


def target_at(e: float, n: float):  # type: ignore[no-untyped-def]
    from lavlink.bridge.world import Target
    return Target(*geo(e, n), 120.0, 300.0)


def track(key: str, e: float, n: float, r: float, **kw: float) -> ThreatTrack:
    return ThreatTrack(key, "lav", *geo(e, n), r, **kw)


def test_planning_problem_in_map_units_with_moving_threats_predicted() -> None:
    w = world_with([track("lav:1:1", 50_000, 0, 5000), track("lav:1:2", 30_000, -20_000, 3000, vel_north_mps=10.0)])
    p = build_problem(w, BridgeConfig(), now_s=0.0)
    assert not isinstance(p, str)
    sc = p.scenario
    assert sc.start == pytest.approx((0.0, 0.0), abs=1e-6) and sc.target == pytest.approx((100.0, 0.0), abs=1e-3)
    assert sc.threats[0].position == pytest.approx((50.0, 0.0), abs=1e-3) and sc.threats[0].radius == 5.25   # 250 m margin
    # flying east at 30 m/s the vehicle passes x = 30 km after 1000 s; prediction stops at the 600 s
    # horizon, by when the threat has come 6 km north
    assert sc.threats[1].position == pytest.approx((30.0, -14.0), abs=1e-3)
    long = replace(BridgeConfig(), replan=replace(BridgeConfig().replan, horizon_s=2000.0))
    p2 = build_problem(w, long, now_s=0.0)
    assert not isinstance(p2, str) and p2.scenario.threats[1].position == pytest.approx((30.0, -10.0), abs=1e-3)
    assert p.keys == ("lav:1:1", "lav:1:2")
    assert build_problem(World(), BridgeConfig(), 0.0) == "no home position"


def test_prediction_is_capped_at_the_horizon() -> None:
    t = track("lav:1:2", 30_000, -20_000, 3000, vel_north_mps=10.0)
    at = predicted_en(t, FRAME, np.zeros(2), np.array([100_000.0, 0.0]), 30.0, 0.0, horizon_s=100.0)
    assert at == pytest.approx([30_000, -19_000], abs=1.0)


def test_triggers() -> None:
    cfg = BridgeConfig()
    near = track("lav:1:1", 50_000, 2000, 5000)
    w = world_with([near])
    assert replan_reasons(None, w, cfg, 0.0) == ["initial"]
    route = np.array([[0.0, 0.0], [50_000.0, -8000.0], [100_000.0, 0.0]])
    basis = PlanBasis(home=FRAME, target=w.target, threats=w.threats, route_en_m=route)  # type: ignore[arg-type]
    assert replan_reasons(basis, w, cfg, 0.0) == []
    # a far threat does not matter; one near the route does
    assert replan_reasons(basis, apply(w, ThreatUpsert(track("lav:1:9", 50_000, 90_000, 1000))), cfg, 0.0) == []
    assert replan_reasons(basis, apply(w, ThreatUpsert(track("lav:1:9", 70_000, -5000, 1000))), cfg, 0.0) \
        == ["threat added"]
    # moved below the threshold: nothing; above: replan
    assert replan_reasons(basis, apply(w, ThreatUpsert(replace(near, lat_deg=near.lat_deg + 1e-6))), cfg, 0.0) == []
    moved = apply(w, ThreatUpsert(track("lav:1:1", 50_000, 1000, 5000)))
    assert replan_reasons(basis, moved, cfg, 0.0) == ["threat moved"]
    assert replan_reasons(basis, apply(w, ThreatsClear("lav")), cfg, 0.0) == ["threat removed"]
    assert replan_reasons(basis, apply(w, TargetSet(target_at(100_000, 5000))), cfg, 0.0) == ["target moved"]
    # a moving threat far from the route now, predicted onto it within the horizon (600 s)
    crossing = track("lav:1:7", 75_000, 30_000, 2000, vel_north_mps=-57.0)
    assert replan_reasons(basis, apply(w, ThreatUpsert(crossing)), cfg, 0.0) == ["threat crosses route"]
    # the vehicle far from its route
    ing = Ingestor(cfg)
    off = feed(ing, w, position(*geo(20_000, 20_000)))
    assert replan_reasons(basis, off, cfg, 0.0) == ["off route"]
    assert replan_reasons(basis, apply(w, HomeSet(LocalFrame(47.0, 8.0, 0.0))), cfg, 0.0) == ["home moved"]


def test_missions_end_in_a_loiter_and_carry_the_ardupilot_home_placeholder() -> None:
    route = np.array([[1000.0, 0.0], [2000.0, 500.0], [3000.0, 0.0]])
    ap = mission_from_route(FRAME, route, altitude_m=120.0, loiter_radius_m=250.0, autopilot="ardupilot")
    px = mission_from_route(FRAME, route, altitude_m=120.0, loiter_radius_m=250.0, autopilot="px4")
    assert [i.command for i in ap.items] == [16, 16, 16, 17] and ap.first_seq == 1
    assert [i.command for i in px.items] == [16, 16, 17] and px.first_seq == 0
    assert [i.seq for i in ap.items] == [0, 1, 2, 3]
    assert ap.items[-1].param3 == 250.0 and ap.items[1].alt_m == 120.0
    e, n = FRAME.to_enu(ap.items[2].lat_deg, ap.items[2].lon_deg)
    assert (float(e), float(n)) == pytest.approx((2000.0, 500.0), abs=0.02)   # degE7 rounding


def _stateless(config: BridgeConfig) -> BridgeConfig:
    """``config`` without the state folder that load_bridge_config fills in (the user's)."""
    return replace(config, security=replace(config.security, state_dir=""))


def test_bridge_config_file_and_errors(tmp_path) -> None:  # type: ignore[no-untyped-def]
    assert _stateless(load_bridge_config(CONFIGS / "bridge.toml")) == BridgeConfig()
    bad = tmp_path / "b.toml"
    bad.write_text("[planner]\nmethod = 'astar'\n")
    with pytest.raises(ConfigError, match=r"b.toml: planner.method: expected one of"):
        load_bridge_config(bad)
    with pytest.raises(ConfigError, match=r"target.lat: expected a value"):
        parse_bridge_config({"target": {"lon": 0.0}}, "x.toml")
    assert _stateless(load_bridge_config(None)) == BridgeConfig()          # no file: the documented defaults


def vehicle_heartbeat(config: BridgeConfig, autopilot: int, custom_mode: int = 0) -> object:
    """A HEARTBEAT (fixed wing) with the vehicle's ids naming ``autopilot``."""
    return wire(MAV.MAVLink_heartbeat_message(1, autopilot, 0, custom_mode, 4, 3),
                src=(config.ids.vehicle_system, config.ids.vehicle_component))


def test_a_heartbeat_naming_another_autopilot_is_refused_once_the_vehicles_is_known() -> None:
    """Spoofed vehicle HEARTBEATs must not flip the mission conventions (home at seq 0 or not)."""
    config = BridgeConfig()
    ing = Ingestor(config)
    ardupilot, px4 = vehicle_heartbeat(config, 3, 10), vehicle_heartbeat(config, 12)
    world = feed(ing, World(), ardupilot)
    assert world.vehicle_autopilot == 3 and world.vehicle_mode == 10
    out = ing.ingest(px4, world, 1.0)
    assert isinstance(out, Rejected) and "another autopilot" in out.reason
    assert ing.rejected[out.reason] == 1
    assert feed(ing, world, ardupilot, now=2.0).heartbeat_s == 2.0      # the genuine one still counts


def test_a_first_heartbeat_naming_an_unknown_autopilot_does_not_lock_the_real_one_out() -> None:
    """A corrupted or spoofed first HEARTBEAT with the vehicle's ids (autopilot 17: no autopilot
    lavlink knows) must not pin the flavour: the vehicle's ArduPilot HEARTBEAT that follows is taken,
    and from then on the unknown one is refused."""
    config = BridgeConfig()
    ing = Ingestor(config)
    unknown, ardupilot = vehicle_heartbeat(config, 17), vehicle_heartbeat(config, 3, 10)
    world = feed(ing, World(), unknown)
    assert world.vehicle_autopilot == 17 and vehicle_autopilot(world, config) is None   # no missions yet
    world = feed(ing, world, ardupilot, now=1.0)
    assert world.vehicle_autopilot == 3 and vehicle_autopilot(world, config) is ARDUPILOT
    out = ing.ingest(unknown, world, 2.0)
    assert isinstance(out, Rejected) and "another autopilot" in out.reason
