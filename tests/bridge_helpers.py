"""Message factories for the bridge tests: real MAVLink 2 frames, packed and parsed back."""

from __future__ import annotations

from typing import Any

from lavlink.geo import LocalFrame
from lavlink.mavlink.dialect import load
from lavlink.mavlink.items import deg_to_e7

HOME = (47.397742, 8.545594, 488.0)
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
