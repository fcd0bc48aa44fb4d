"""What a PX4 demands of the bridge's missions: the landing ``MIS_TKO_LAND_REQ`` asks for, the
parameter read bytewise, PX4's wandering home, and the px4 profile's navigator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from lavlink_sim.px4_navigator import NavigatorState, refusals

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.ingest import Ingestor
from lavlink.bridge.px4_rules import mission_for_vehicle, param_requests, refusal_before_upload
from lavlink.bridge.world import HomeSet, ParamSeen, World, apply
from lavlink.foundations.geo import LocalFrame
from lavlink.foundations.settings import ConfigError
from lavlink.mavlink.autopilot import ARDUPILOT, PX4
from lavlink.mavlink.dialects import lavlink_v20 as d
from lavlink.mavlink.items import MissionItem
from lavlink.mavlink.px4_wire import bytewise_float
from lavlink.mission.landing import LandingConfig, landing_items, route_items, with_landing
from lavlink.mission.route import mission_from_route
from tests.bridge_helpers import MAV, home_position, wire

FRAME = LocalFrame(47.397742, 8.545594, 0.0)
LANDING = LandingConfig(47.397742, 8.545594, heading_deg=90.0)


def _mission():  # type: ignore[no-untyped-def]
    return mission_from_route(FRAME, np.array([[1000.0, 0.0], [2000.0, 500.0]]), altitude_m=100.0,
                              loiter_radius_m=150.0, autopilot="px4")


def _world(req: float | None) -> World:
    w = apply(World(), HomeSet(FRAME))
    return w if req is None else apply(w, ParamSeen("MIS_TKO_LAND_REQ", req))


def _config(landing: LandingConfig | None = LANDING) -> BridgeConfig:
    c = BridgeConfig()
    return replace(c, mission=replace(c.mission, landing=landing))


def test_the_landing_is_the_pattern_px4_checks_and_comes_after_the_route() -> None:
    items = landing_items(LANDING, FRAME, 3)
    assert [it.command for it in items] == [d.MAV_CMD_DO_LAND_START, d.MAV_CMD_NAV_LOITER_TO_ALT, d.MAV_CMD_NAV_LAND]
    assert [it.seq for it in items] == [3, 4, 5] and items[0].frame == d.MAV_FRAME_MISSION
    centre, touch = FRAME.point_en(items[1].lat_deg, items[1].lon_deg), FRAME.point_en(items[2].lat_deg, items[2].lon_deg)
    assert np.allclose(touch - centre, [900.0, 0.0], atol=0.5)              # landing run eastwards
    assert items[1].alt_m == 50.0 and items[1].param2 == 150.0 and items[2].alt_m == 0.0
    assert LANDING.glide_deg == pytest.approx(math.degrees(math.atan2(50.0, math.sqrt(900 ** 2 - 150 ** 2))))
    m = _mission()
    landed = with_landing(m, LANDING, FRAME)
    assert landed.items[:len(m.items)] == m.items and len(landed.items) == len(m.items) + 3
    assert route_items(landed) == m.items and np.array_equal(landed.route_en_m, m.route_en_m)
    assert refusals(landed.items, {"MIS_TKO_LAND_REQ": 2, "FW_LND_ANG": 5.0}, home_alt_m=0.0) == []


@pytest.mark.parametrize("field,value,says", [
    ("approach_distance_m", 120.0, "inside the approach circle"),
    ("approach_alt_m", 150.0, "glide slope"),
    ("land_alt_m", 60.0, "above land_alt_m"),
])
def test_a_landing_px4_would_refuse_is_refused_when_the_config_is_read(field: str, value: float, says: str) -> None:
    with pytest.raises(ConfigError, match=says):
        LandingConfig(47.4, 8.5, **{field: value})


def test_a_mission_px4_will_refuse_is_not_uploaded_and_says_what_to_change() -> None:
    m = _mission()
    assert refusal_before_upload(m, _world(None), PX4) is None                 # unknown yet: upload, then hear
    assert refusal_before_upload(m, _world(0), PX4) is None
    for req in (2, 5):
        said = refusal_before_upload(m, _world(req), PX4)
        assert said is not None and said.startswith("not uploaded") and "[mission.landing]" in said
    assert "takeoff" in (refusal_before_upload(m, _world(1), PX4) or "")
    assert refusal_before_upload(with_landing(m, LANDING, FRAME), _world(2), PX4) is None
    assert refusal_before_upload(m, _world(2), ARDUPILOT) is None              # ArduPilot never refuses after ACK


def test_the_landing_is_appended_for_a_px4_unless_it_wants_both_or_neither() -> None:
    m = _mission()
    for req in (None, 0, 2, 5):
        assert len(mission_for_vehicle(m, _world(req), _config(), PX4).items) == len(m.items) + 3
    assert mission_for_vehicle(m, _world(4), _config(), PX4) is m
    assert mission_for_vehicle(m, _world(2), _config(None), PX4) is m
    assert mission_for_vehicle(m, _world(2), _config(), ARDUPILOT) is m


def test_the_parameter_is_asked_of_a_px4_until_it_answers() -> None:
    config = BridgeConfig()
    [req] = param_requests(_world(None), PX4, config, MAV)
    assert req.get_type() == "PARAM_REQUEST_READ" and req.param_id == "MIS_TKO_LAND_REQ" and req.param_index == -1
    assert param_requests(_world(2), PX4, config, MAV) == [] and param_requests(_world(None), ARDUPILOT, config, MAV) == []


def test_px4_parameters_are_read_bytewise_and_only_the_watched_ones() -> None:
    config = BridgeConfig()
    ing = Ingestor(config)
    world = apply(World(), HomeSet(FRAME))
    world = replace(world, vehicle_autopilot=d.MAV_AUTOPILOT_PX4)
    src = (config.ids.vehicle_system, config.ids.vehicle_component)
    req = wire(MAV.MAVLink_param_value_message(b"MIS_TKO_LAND_REQ", bytewise_float(2), d.MAV_PARAM_TYPE_INT32, 900, 1), src)
    assert ing.ingest(req, world, 0.0) == ParamSeen("MIS_TKO_LAND_REQ", 2.0)
    other = wire(MAV.MAVLink_param_value_message(b"CAL_BARO0_ID", bytewise_float(7), d.MAV_PARAM_TYPE_INT32, 900, 2), src)
    assert ing.ingest(other, world, 0.0) is None
    assert ing.ingest(wire(MAV.MAVLink_param_value_message(b"MIS_TKO_LAND_REQ", bytewise_float(0),
                                                           d.MAV_PARAM_TYPE_INT32, 900, 1), (9, 1)), world, 0.0) is None


def test_px4s_wandering_home_is_the_same_home_and_a_real_move_is_not() -> None:
    ing = Ingestor(BridgeConfig())
    world = apply(World(), HomeSet(LocalFrame(47.397742, 8.545594, 488.0)))
    assert ing.ingest(home_position(47.397745, 8.545591, 488.0), world, 0.0) is None        # 0.4 m: SIH's float32
    assert isinstance(ing.ingest(home_position(47.3978, 8.545594, 488.0), world, 0.0), HomeSet)   # 6 m
    assert isinstance(ing.ingest(home_position(47.397742, 8.545594, 495.0), world, 0.0), HomeSet)


ITEMS = {"MIS_TKO_LAND_REQ": 2, "FW_LND_ANG": 5.0}


def _wp(seq: int, e: float, n: float, alt: float = 100.0, command: int = d.MAV_CMD_NAV_WAYPOINT) -> MissionItem:
    lat, lon = FRAME.to_geodetic(e, n)
    return MissionItem(seq, command, round(float(lat) * 1e7), round(float(lon) * 1e7), alt)


@pytest.mark.parametrize("items,params,refused", [
    ([_wp(0, 0, 1000), _wp(1, 0, 2000, command=d.MAV_CMD_NAV_LOITER_UNLIM)], ITEMS, ["navigator_mis_land_missing"]),
    ([_wp(0, 0, 1000), _wp(1, 0, 2000, command=d.MAV_CMD_NAV_LOITER_UNLIM)], {**ITEMS, "MIS_TKO_LAND_REQ": 0}, []),
    ([_wp(0, 0, 1000), _wp(1, 0, 1200, 50.0), _wp(2, 0, 1300, 0.0, command=d.MAV_CMD_NAV_LAND)], ITEMS,
     ["navigator_mis_glide_slope_too_steep"]),
    ([_wp(0, 0, 1000), _wp(1, 0, 1000, command=d.MAV_CMD_NAV_TAKEOFF)], {**ITEMS, "MIS_TKO_LAND_REQ": 0},
     ["navigator_mis_takeoff_not_first"]),
    ([_wp(0, 0, 1000), _wp(1, 0, 2000, command=d.MAV_CMD_NAV_VTOL_LAND)], ITEMS, ["navigator_mis_vtol_items"]),
    ([_wp(0, 0, 1000), MissionItem(1, 112, frame=d.MAV_FRAME_MISSION)], ITEMS, ["navigator_mis_unsup_cmd"]),
    ([_wp(0, 0, 1000)] + list(landing_items(LANDING, FRAME, 1)), {**ITEMS, "MIS_TKO_LAND_REQ": 4},
     ["navigator_mis_add_to_or_rm_land"]),
])
def test_the_profiles_navigator_refuses_what_pxs_does(items: list[MissionItem], params: dict, refused: list[str]) -> None:
    assert refusals(items, params, home_alt_m=0.0) == refused


def test_a_refused_mission_keeps_reporting_no_mission_outside_auto_until_reset() -> None:
    """PX4 SITL: after a refusal, a valid mission at item 1, nothing reached, not in AUTO.MISSION."""
    nav = NavigatorState()
    assert nav.update(3, False, False, 0) == d.MISSION_STATE_NO_MISSION
    nav.valid = True
    assert nav.update(3, False, False, 1) == d.MISSION_STATE_NO_MISSION          # as it was
    assert nav.update(3, False, True, 1) == d.MISSION_STATE_ACTIVE
    nav.reached = 1
    assert nav.update(3, False, False, 1) == d.MISSION_STATE_PAUSED
    assert NavigatorState(valid=True).update(3, False, False, 0) == d.MISSION_STATE_NOT_STARTED


def test_lavlink_status_and_the_commands_say_refused_never_accepted() -> None:
    from lavlink.mavlink.result import MissionResult
    from lavlink.operator.protocol import KIND_CYCLE, CycleInfo

    msg = MAV.MAVLink_lav_cycle_message(255, 190, 43000, 1, 1, 0, 0, 1, KIND_CYCLE, 2, 5, int(MissionResult.REFUSED),
                                        1, 7, 1, 1.8, 22.0, 90.0, 0.5, b"replan 2: error, upload REFUSED")
    info = CycleInfo.of(msg)
    assert info.upload == "REFUSED" and info.refused and not info.settled_ok
    assert info.line().endswith("the vehicle REFUSED to fly the new plan") and "ACCEPTED the" not in info.line()
