"""MAVSDK as an independent peer, both ways, over real UDP on 127.0.0.1.

- MAVSDK ``mission_raw`` as the ground station against our SITL vehicle;
- our client against MAVSDK's ``MissionRawServer`` (MAVSDK acting as the autopilot).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import pytest
from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
from mavsdk.plugins.mission_raw.mission_raw import MissionItem as RawItem
from mavsdk.plugins.mission_raw.mission_raw import MissionRaw
from mavsdk.plugins.mission_raw_server.mission_raw_server import MissionRawServer, MissionRawServerResult

from lavlink.mavlink.items import MissionItem, MissionType, same_mission
from lavlink.mavlink.link import MavLink
from lavlink.mavlink.operations import MissionLink
from lavlink.mavlink.result import MissionResult
from lavlink.replay.tlog_reader import TlogReader
from lavlink.mavlink.transfer import TransferConfig
from lavlink_sim.vehicle import SitlVehicle

pytestmark = pytest.mark.e2e   # real UDP sockets, the SITL vehicle or child processes

SUCCESS = 1  # MissionRawResult.SUCCESS


@pytest.fixture(scope="module", autouse=True)
def quiet_mavsdk() -> None:
    log_subscribe(lambda *args: True)  # MAVSDK logs to stdout unless a callback takes the lines


@pytest.fixture
def mavsdk_instance() -> Iterator[Any]:
    made: list[Mavsdk] = []

    def make(component_type: ComponentType) -> Mavsdk:
        sdk = Mavsdk(Configuration.create_with_component_type(component_type))
        made.append(sdk)
        return sdk

    yield make
    for sdk in made:
        sdk.destroy()


def to_raw(it: MissionItem) -> RawItem:
    return RawItem(
        seq=it.seq, frame=it.frame, command=it.command, current=it.current, autocontinue=it.autocontinue,
        param1=it.param1, param2=it.param2, param3=it.param3, param4=it.param4,
        x=it.lat_e7, y=it.lon_e7, z=it.alt_m, mission_type=int(it.mission_type),
    )


def from_raw(r: Any) -> MissionItem:
    return MissionItem(r.seq, r.command, r.x, r.y, r.z, r.param1, r.param2, r.param3, r.param4, r.frame, r.current, r.autocontinue, r.mission_type)


def plan(n: int, lat: float, lon: float) -> list[MissionItem]:
    items = [MissionItem.waypoint(i, lat + 0.002 * i, lon + 0.001 * (i % 3), 90.0 + i, acceptance_m=15.0) for i in range(n)]
    return items + [MissionItem.loiter(n, lat, lon, 100.0, 120.0, clockwise=False)]


@pytest.mark.sitl(speedup=10.0, autopilot="ardupilot")
def test_mavsdk_gcs_against_sitl_vehicle(sitl_vehicle: SitlVehicle, mavsdk_instance: Any) -> None:
    sdk = mavsdk_instance(ComponentType.GROUND_STATION)
    assert int(sdk.add_any_connection(sitl_vehicle.mavsdk_url)) == 0
    system = sdk.first_autopilot(10.0)
    assert system is not None
    raw = MissionRaw(system)
    lat, lon, _ = sitl_vehicle.options.home
    mission = plan(6, lat, lon)
    mission[0] = replace(mission[0], current=1)  # MAVSDK insists on exactly one current item
    assert int(raw.upload_mission([to_raw(it) for it in mission])) == SUCCESS
    held = sitl_vehicle.mission()
    assert same_mission(held[1:], mission[1:]) and held[0].frame == 5  # seq 0 became home
    down = [from_raw(r) for r in raw.download_mission()]
    assert same_mission(down, held)
    assert int(raw.set_current_mission_item(3)) == SUCCESS
    assert sitl_vehicle.wait_for(lambda v: v.current_seq() == 3, 5.0)
    fence = [MissionItem(0, 5004, round(lat * 1e7), round((lon + 0.02) * 1e7), 0.0, param1=200.0, frame=5, mission_type=MissionType.FENCE)]
    assert int(raw.upload_geofence([to_raw(fence[0])])) == SUCCESS
    assert same_mission(sitl_vehicle.mission(MissionType.FENCE), fence) and same_mission(sitl_vehicle.mission()[1:], mission[1:])
    assert int(raw.clear_mission()) == SUCCESS
    assert len(sitl_vehicle.mission()) <= 1  # MAVSDK clears an ArduPilot by uploading home only


def test_our_client_against_mavsdk_mission_raw_server(mavsdk_instance: Any, tmp_path) -> None:
    incoming: list[tuple[int, list[MissionItem]]] = []
    arrived = threading.Condition()

    def on_incoming(result: MissionRawServerResult, mission_plan: Any, _user: Any) -> None:
        with arrived:
            incoming.append((int(result), [from_raw(r) for r in mission_plan.mission_items]))
            arrived.notify_all()

    with MavLink("udpin:127.0.0.1:0", tlog=tmp_path / "gcs.tlog") as link:
        _, port = link.local_address
        sdk = mavsdk_instance(ComponentType.AUTOPILOT)
        assert int(sdk.add_any_connection(f"udpout://127.0.0.1:{port}")) == 0
        server = MissionRawServer(sdk.server_component())
        server.subscribe_incoming_mission(on_incoming)
        peer = link.wait_heartbeat(10.0)  # MAVSDK's autopilot heartbeat (autopilot type not INVALID)
        assert peer is not None
        quick = TransferConfig(timeout_s=0.5, item_timeout_s=0.25, retries=5)
        client = MissionLink(link, *peer, config=quick)
        mission = plan(9, 47.1, 8.2)
        assert client.upload(mission).result is MissionResult.ACCEPTED
        with arrived:
            assert arrived.wait_for(lambda: incoming, timeout=5.0)
        assert incoming[0][0] == int(MissionRawServerResult.SUCCESS) and same_mission(incoming[0][1], mission)
        down = client.download()
        assert down.result is MissionResult.ACCEPTED and same_mission(down.items, mission)
        # MAVSDK's server does not answer MAV_CMD_DO_SET_MISSION_CURRENT: the fallback must work
        assert client.set_current(2).result is MissionResult.ACCEPTED
        assert client.clear().result is MissionResult.ACCEPTED
    sent = [m.get_type() for m in TlogReader(tmp_path / "gcs.tlog").messages() if m.get_srcSystem() == 255]
    assert "COMMAND_LONG" in sent and "MISSION_SET_CURRENT" in sent
