"""What the bridge tests share: message factories (real MAVLink 2 frames, packed and parsed back),
and a rig of the SITL vehicle, the bridge and a threat feed over real UDP on 127.0.0.1."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from lavlink_sim.feed import ThreatFeed
from lavlink_sim.vehicle import SitlVehicle, VehicleOptions

from lavlink.bridge.bridge import Bridge
from lavlink.bridge.config import BridgeConfig, TargetConfig, unsigned_config
from lavlink.bridge.problem import distance_to_polyline
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.dialect import load
from lavlink.mavlink.items import MissionItem, deg_to_e7, same_mission
from lavlink.foundations.polling import wait_until

HOME = VehicleOptions().home     # the SITL vehicle starts over it
FRAME = LocalFrame(*HOME)
MAV = load()


def geo(e: float, n: float) -> tuple[float, float]:
    """(lat, lon) of a point ``e`` metres east and ``n`` north of HOME."""
    lat, lon = FRAME.to_geodetic(e, n)
    return float(lat), float(lon)


def wire(msg: Any, src: tuple[int, int] = (250, 190)) -> Any:
    """``msg`` as the bridge would receive it from ``src``: packed into a frame and decoded."""
    sender = MAV.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    data = msg.pack(sender)
    receiver = MAV.MAVLink(None)
    out = receiver.parse_buffer(bytes(data))
    assert out and len(out) == 1, out
    return out[0]


def threat(tid: int, lat: float, lon: float, radius: float, *, action: int = 0, degree: float = 1.0,
           vn: float = 0.0, ve: float = 0.0, src: tuple[int, int] = (250, 190), lat_e7: int | None = None) -> Any:
    return wire(MAV.MAVLink_lav_threat_message(0, tid, action, deg_to_e7(lat) if lat_e7 is None else lat_e7,
                                               deg_to_e7(lon), radius, degree, vn, ve), src)


def target(lat: float, lon: float, alt: float = 120.0, loiter: float = 0.0) -> Any:
    return wire(MAV.MAVLink_lav_target_message(deg_to_e7(lat), deg_to_e7(lon), alt, loiter))


def position(lat: float, lon: float, rel_alt_m: float = 120.0, vn: float = 0.0, ve: float = 0.0,
             src: tuple[int, int] = (1, 1)) -> Any:
    return wire(MAV.MAVLink_global_position_int_message(0, deg_to_e7(lat), deg_to_e7(lon), 0,
                                                         int(rel_alt_m * 1000), int(vn * 100), int(ve * 100), 0,
                                                         0), src)


def home_position(lat: float = HOME[0], lon: float = HOME[1], alt: float = HOME[2],
                  src: tuple[int, int] = (1, 1)) -> Any:
    return wire(MAV.MAVLink_home_position_message(deg_to_e7(lat), deg_to_e7(lon), int(alt * 1000), 0, 0, 0,
                                                   [1, 0, 0, 0], 0, 0, 0, 0), src)


def adsb(icao: int, lat: float, lon: float, *, flags: int = 1 | 4 | 8, heading_deg: float = 90.0,
         speed_mps: float = 100.0, tslc: int = 0) -> Any:
    return wire(MAV.MAVLink_adsb_vehicle_message(icao, deg_to_e7(lat), deg_to_e7(lon), 0, 1000 * 1000,
                                                  int(heading_deg * 100), int(speed_mps * 100), 0, b"TEST",
                                                  1, tslc, flags, 0), (200, 1))


TARGET_EN = (30_000.0, 0.0)


@dataclass
class Rig:
    vehicle: SitlVehicle
    bridge: Bridge
    feed: ThreatFeed

    def accepted(self) -> int:
        return self.bridge.snapshot().uploads_accepted

    def wait_accepted(self, count: int, timeout_s: float = 5.0) -> bool:
        return wait_until(lambda: self.accepted() >= count, timeout_s)

    def holds(self, items: tuple[MissionItem, ...]) -> bool:
        """Whether the vehicle's stored mission is ``items`` (by meaning; home is the vehicle's)."""
        return same_mission(self.vehicle.mission(), items, home_at_seq0=self.vehicle.options.home_seq0)

    def route_en(self, items: tuple[MissionItem, ...]) -> np.ndarray:
        first = 1 if self.vehicle.options.home_seq0 else 0   # ArduPilot: seq 0 is home
        nav = [it for it in items if it.seq >= first]
        return np.array([[float(c) for c in FRAME.to_enu(it.lat_deg, it.lon_deg)] for it in nav])

    def vehicle_en(self) -> np.ndarray:
        lat, lon, _ = self.vehicle.position()
        return np.array([float(c) for c in FRAME.to_enu(lat, lon)])

    def threat(self, tid: int, e: float, n: float, r: float) -> None:
        self.feed.threat(tid, *geo(e, n), r)


def make_config(**planner: object) -> BridgeConfig:
    base = unsigned_config(BridgeConfig())     # 127.0.0.1 only; signing has its own tests (test_sec_*)
    planner = {"n": 12, "evaluations": 2500, **planner}
    return replace(base, planner=replace(base.planner, **planner),
                   replan=replace(base.replan, debounce_s=0.02))


class rig_context:
    """SITL vehicle + bridge + feed; everything stopped on exit."""

    def __init__(self, config: BridgeConfig | None = None, target_en: tuple[float, float] | None = TARGET_EN,
                 speedup: float = 5.0, listen: str = "udpin:127.0.0.1:0", tlog: object = None,
                 autopilot: str = "ardupilot", vehicle_url: Callable[[SitlVehicle], str] | None = None,
                 vehicle_params: tuple[tuple[str, float], ...] = ()) -> None:
        self.config = config or make_config()
        self.target_en, self.speedup, self.listen, self.tlog = target_en, speedup, listen, tlog
        self.autopilot, self.vehicle_url, self.vehicle_params = autopilot, vehicle_url, vehicle_params

    def __enter__(self) -> Rig:
        self.vehicle = SitlVehicle(VehicleOptions(listen=self.listen, home=HOME, speed_mps=30.0,
                                                  speedup=self.speedup, autopilot=self.autopilot,
                                                  params=self.vehicle_params)).start()
        target = TargetConfig(*geo(*self.target_en), 120.0, 300.0) if self.target_en else None
        url = self.vehicle_url(self.vehicle) if self.vehicle_url is not None else self.vehicle.url
        self.bridge = Bridge(self.config, url, "udpin:127.0.0.1:0", target=target, tlog=self.tlog).start()
        host, port = self.bridge.listen_link.local_address
        self.feed = ThreatFeed(f"udpout:{host}:{port}").start()
        return Rig(self.vehicle, self.bridge, self.feed)

    def __exit__(self, *exc: object) -> None:
        self.feed.stop()
        self.bridge.stop()
        self.vehicle.stop()


def avoids(route: np.ndarray, centre: tuple[float, float], radius: float) -> bool:
    return distance_to_polyline(np.array(centre), route) >= radius
