"""The fleet's settings and its sans-IO core: [[vehicle]] tables, who is a vehicle, what is shared."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lavlink.bridge.config import parse_bridge_config
from lavlink.bridge.fleet import FleetCore, vehicle_settings
from lavlink.bridge.world import TargetSet
from lavlink.foundations.settings import ConfigError
from tests.bridge_helpers import MAV, geo, home_position, position, target, threat, wire


def heartbeat(system: int, autopilot: int = 3, type_: int = 1, component: int = 1):  # type: ignore[no-untyped-def]
    return wire(MAV.MAVLink_heartbeat_message(type_, autopilot, 0, 10, 4, 3), (system, component))


@pytest.mark.parametrize("table, expected", [
    ({"vehicle": [{"system": 2, "tarket": [47.4, 8.5]}]}, "vehicle[0].tarket: expected one of the keys"),
    ({"vehicle": [{"system": 2, "target": [47.4]}]}, "vehicle[0].target: expected [lat, lon] in degrees"),
    ({"vehicle": [{"system": 2}, {"system": 2}]}, "system 2 appears twice"),
    ({"vehicle": [{"target": [47.4, 8.5]}]}, "vehicle[0].system: expected a value"),
    ({"vehicle": [{"system": s} for s in range(1, 5)], "fleet": {"max_vehicles": 3}},
     "vehicle: expected at most fleet.max_vehicles = 3 [[vehicle]] tables, got 4"),
    ({"fleet": {"separation_m": -1}}, "fleet.separation_m: expected a number >= 0"),
])
def test_a_bad_fleet_setting_is_one_line_naming_the_file_and_the_field(table: dict, expected: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_bridge_config(table, "fleet.toml")
    assert str(err.value).startswith("fleet.toml: ") and expected in str(err.value)


def test_a_vehicles_own_settings_override_the_shared_ones() -> None:
    config = parse_bridge_config({"mission": {"altitude_m": 120.0},
                                  "vehicle": [{"system": 3, "altitude_m": 250.0, "loiter_radius_m": 150.0}]})
    own = vehicle_settings(config, config.vehicle[0])
    assert (own.ids.vehicle_system, own.mission.altitude_m, own.mission.loiter_radius_m) == (3, 250.0, 150.0)


def test_threats_go_to_every_vehicle_and_a_target_to_the_one_it_names() -> None:
    fleet = FleetCore(parse_bridge_config({}), links=("a", "b"))
    for system, link in ((1, 0), (2, 1)):
        fleet.on_message(heartbeat(system), 0.0, link)
        fleet.on_message(home_position(src=(system, 1)), 0.1, link)
    assert sorted(fleet.vehicles) == [1, 2]
    fleet.on_message(threat(5, *geo(3000.0, 0.0), 500.0), 1.0, None)
    assert all(v.core.world.threat("lav:250:5") is not None for v in fleet.vehicles.values())
    msg = target(*geo(9000.0, 0.0))
    msg.vehicle = 2
    fleet.on_message(msg, 2.0, None)
    assert fleet.vehicles[1].core.world.target is None and fleet.vehicles[2].core.world.target is not None
    # fleet-wide versions: the same change, the same version in every world
    assert fleet.vehicles[2].core.world.version > fleet.vehicles[1].core.world.version
    fleet.on_update(TargetSet(fleet.vehicles[2].core.world.target))          # to all: changes vehicle 1 only
    assert fleet.vehicles[1].core.world.version > fleet.vehicles[2].core.world.version
    fleet.on_message(threat(6, *geo(5000.0, 0.0), 500.0), 3.0, None)          # one change for both
    assert fleet.vehicles[1].core.world.version == fleet.vehicles[2].core.world.version


def test_a_listen_link_never_makes_a_vehicle_and_a_gcs_heartbeat_is_no_autopilot() -> None:
    fleet = FleetCore(parse_bridge_config({}), links=("a",))
    assert fleet.on_message(heartbeat(7), 0.0, None) is None                 # a spoof on the listen link
    fleet.on_message(heartbeat(255, autopilot=8, type_=6), 0.0, 0)            # a GCS on the vehicle link
    fleet.on_message(position(47.4, 8.5, src=(9, 1)), 0.0, 0)                 # no heartbeat first: nobody
    assert sorted(fleet.vehicles) == [1]                                     # only the declared one


def test_the_planning_order_is_priority_then_system_id() -> None:
    config = parse_bridge_config({"vehicle": [{"system": 5}, {"system": 2}, {"system": 9, "priority": 3}]})
    assert [v.system for v in FleetCore(config, links=("a", "b", "c")).ordered()] == [9, 2, 5]


def crossing_fleet():  # type: ignore[no-untyped-def]
    """Two vehicles of a FleetCore flying plans (in AUTO) that meet in the middle at the same moment."""
    from lavlink.bridge.world import HeartbeatSeen, HomeSet, MissionCurrentSet, VehicleFix, VehicleState
    from lavlink.foundations.geo import LocalFrame
    from lavlink.mavlink.autopilot import ARDUPILOT, PLANE_AUTO
    from lavlink.mission.route import mission_from_route

    fleet = FleetCore(parse_bridge_config({"vehicle": [{"system": 1, "link": 1}, {"system": 2, "link": 2}]}),
                      links=("a", "b"))
    home = LocalFrame(*geo(0.0, 0.0), 488.0)
    for system, start, end, vel in ((1, (-1500.0, 0.0), (1500.0, 0.0), (0.0, 25.0)),
                                    (2, (0.0, -1500.0), (0.0, 1500.0), (25.0, 0.0))):
        core = fleet.vehicles[system].core
        lat, lon = geo(*start)
        for update in (HomeSet(home), HeartbeatSeen(0.0, ARDUPILOT.mav_autopilot, PLANE_AUTO), MissionCurrentSet(1, 2),
                       VehicleFix(VehicleState(lat, lon, 120.0, vel[0], vel[1], 0.0))):
            core.on_update(update)
        core.plan_in_force = mission_from_route(home, np.array([end]), altitude_m=120.0, loiter_radius_m=300.0)
    return fleet


def test_the_separation_check_makes_the_later_vehicle_give_way() -> None:
    fleet = crossing_fleet()
    broken = fleet.separation_check(0.0)
    assert [(gives, to) for gives, to, _ in broken] == [(2, 1)] and broken[0][2].distance_m < 50.0
    assert fleet.vehicles[2].core.busy() and not fleet.vehicles[1].core.busy()
    assert fleet.separation_check(0.5) and not fleet.vehicles[1].core.busy()     # asked once


def test_the_separation_check_leaves_each_vehicle_its_re_predicted_approach_to_the_other() -> None:
    fleet = crossing_fleet()
    assert fleet.vehicles[1].predicted_s is None
    fleet.separation_check(2.0)
    one, two = fleet.vehicles[1], fleet.vehicles[2]
    assert one.predicted_s == two.predicted_s == 2.0
    assert [s.system for s in one.predicted] == [2] and [s.system for s in two.predicted] == [1]
    assert one.predicted[0].distance_m == two.predicted[0].distance_m < 50.0 and not one.predicted[0].kept
    # far apart now: the next check names nobody (nothing shares their reach), never the old figure
    from lavlink.bridge.world import VehicleFix, VehicleState
    two.core.plan_in_force = None
    two.core.on_update(VehicleFix(VehicleState(*geo(0.0, 60000.0), 120.0, 0.0, 0.0, 0.0)))
    fleet.separation_check(3.0)
    assert one.predicted == () and one.predicted_s == 3.0


def test_a_vehicle_that_found_no_way_round_makes_the_other_keep_clear_of_it() -> None:
    margin = crossing_fleet().separation_check(0.0)[0][2].margin_m
    fleet = crossing_fleet()
    fleet.vehicles[2].known_short = {1: margin}        # its plan in force is the least short there was
    fleet.separation_check(0.0)
    assert fleet.yields() == {1: frozenset({2})} and fleet.vehicles[1].core.busy()
    assert not fleet.vehicles[2].core.busy()


def test_a_vehicle_that_cannot_give_way_is_given_way_to() -> None:
    from lavlink.bridge.world import VehicleFix, VehicleState

    fleet = crossing_fleet()
    core = fleet.vehicles[2].core
    core.plan_in_force = None                       # flies nothing of the bridge's: it holds where it is,
    core.on_update(VehicleFix(VehicleState(*geo(300.0, 0.0), 120.0, 0.0, 0.0, 0.0)))   # on vehicle 1's route
    broken = fleet.separation_check(0.0)
    assert broken and broken[0][:2] == (1, 2) and fleet.vehicles[1].core.busy()


def test_a_status_answer_reports_the_latest_re_prediction_and_the_certificate_only_before_it() -> None:
    from types import SimpleNamespace

    from lavlink.bridge.bridge import BridgeStats
    from lavlink.bridge.desk_fleet import VehicleView, vehicle_items
    from lavlink.bridge.intent import Separation
    from lavlink.bridge.world import World

    # a plan in force made at t = 4 s, whose certificate named vehicle 2
    good = SimpleNamespace(job=SimpleNamespace(cycle=3, queued_s=4.0), mission=None, result=None,
                           separation=(Separation(2, 700.0, 20.0, 340.0, 360.0),))

    def item(**kw):  # type: ignore[no-untyped-def]
        view = VehicleView(1, 0, World(), BridgeStats(), good, False, 0, 120.0, **kw)
        return vehicle_items([view], (255, 190), 1, 10.0, {})[0]

    before = item()                                                   # no check yet: the certificate
    assert (before.separation_m, before.separation_system, before.separation_s) == (700.0, 2, 14.0)
    seen = item(predicted=(Separation(2, 900.0, 30.0, 350.0, 550.0), Separation(3, 400.0, 12.0, 320.0, 80.0)),
                predicted_s=8.0)
    # the tightest (smallest margin), its time counted from now (the check ran 2 s ago)
    assert (seen.separation_m, seen.separation_system, seen.separation_s, seen.separation_required_m) == \
        (400.0, 3, 10.0, 320.0)
    nobody = item(predicted=(), predicted_s=8.0)      # the check found nobody within reach: not the old figure
    assert math.isnan(nobody.separation_m) and nobody.separation_system == 0
