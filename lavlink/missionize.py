"""Planned paths as mission items: NAV_WAYPOINTs at the cruise altitude, a LOITER_UNLIM at the end.

Ending every plan in an unlimited loiter at the target means that a late or failed replan always
leaves the vehicle somewhere safe. ArduPilot keeps home at seq 0, so its missions carry a home
placeholder there and the first waypoint is seq 1; PX4's start at seq 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from lavlink.geo import LocalFrame
from lavlink.mavlink.items import MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_INT, MissionItem, deg_to_e7


@dataclass(frozen=True)
class Mission:
    """Items ready to upload, and the seq of the first item to fly."""

    items: tuple[MissionItem, ...]
    first_seq: int


def mission_from_route(frame: LocalFrame, route_en_m: ArrayLike, *, altitude_m: float,
                       loiter_radius_m: float, target_alt_m: float | None = None,
                       acceptance_radius_m: float = 0.0, autopilot: str = "ardupilot") -> Mission:
    """Items for a route given as east/north metres from ``frame``'s origin, without its start.

    The last point is the target: it becomes the loiter; the others are waypoints.
    """
    points = np.atleast_2d(np.asarray(route_en_m, dtype=float))
    if points.shape[0] < 1 or points.shape[1] != 2 or not np.all(np.isfinite(points)):
        raise ValueError("a route needs at least the target, as finite (east, north) metres")
    lat, lon = frame.to_geodetic(points[:, 0], points[:, 1])
    items: list[MissionItem] = []
    if autopilot == "ardupilot":
        items.append(MissionItem(0, MAV_CMD_NAV_WAYPOINT, deg_to_e7(frame.lat_deg), deg_to_e7(frame.lon_deg),
                                 frame.alt_m, frame=MAV_FRAME_GLOBAL_INT))
    elif autopilot != "px4":
        raise ValueError(f"unknown autopilot {autopilot!r}")
    first = len(items)
    for la, lo in zip(lat[:-1], lon[:-1]):
        items.append(MissionItem.waypoint(len(items), float(la), float(lo), altitude_m, acceptance_radius_m))
    items.append(MissionItem.loiter(len(items), float(lat[-1]), float(lon[-1]),
                                    altitude_m if target_alt_m is None else target_alt_m, loiter_radius_m))
    return Mission(items=tuple(items), first_seq=first)
