"""The fleet's settings and its sans-IO core: [[vehicle]] tables, who is a vehicle, what is shared."""

from __future__ import annotations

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
