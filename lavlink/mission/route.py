"""Planned paths as mission items: NAV_WAYPOINTs at the cruise altitude, a LOITER_UNLIM at the end.

Ending every plan in an unlimited loiter at the target means that a late or failed replan always
leaves the vehicle somewhere safe. ArduPilot keeps home at seq 0, so its missions carry a home
placeholder there and the first waypoint is seq 1; PX4's start at seq 0. ArduPilot stores a
waypoint's acceptance radius in one byte and a loiter radius in whole metres, so they are rounded
here: what is uploaded is what the vehicle reports back.

:func:`simplify_route` drops the coded waypoints that a straight leg can replace: the planner's
coding puts a waypoint at every abscissa, most of them on straight stretches, and every item costs
upload time (ArduPilot requests one per 20 ms main-loop tick) and a turn.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_INT
from lavlink.mavlink.items import MissionItem, deg_to_e7


@dataclass(frozen=True, eq=False)
class Mission:
    """Items ready to upload, the seq of the first item to fly, and the route they fly (east/north
    metres from the frame's origin, the target last; the vehicle's start is not in it)."""

    items: tuple[MissionItem, ...]
    first_seq: int
    route_en_m: np.ndarray
    coded_points: int = 0          # the planner's waypoints (with the target) before simplification


def _farthest_skipped(pts: np.ndarray, i: int) -> np.ndarray:
    """For every k > i + 1: the largest distance of the points strictly between i and k from the
    straight leg i-k (all legs at once: one (K, M) array instead of a loop per leg)."""
    a = pts[i]
    ends = pts[i + 2:]                                   # k = i+2 .. n-1
    mids = pts[i + 1:-1]                                 # m = i+1 .. n-2
    ab = ends - a                                        # (K, 2)
    am = mids - a                                        # (M, 2)
    t = np.clip((ab @ am.T) / np.maximum(np.einsum("kj,kj->k", ab, ab), 1e-12)[:, None], 0.0, 1.0)   # (K, M)
    dx = a[0] + t * ab[:, :1] - mids[:, 0]
    dy = a[1] + t * ab[:, 1:] - mids[:, 1]
    d = np.hypot(dx, dy)
    # leg i-k skips the points m < k only
    skipped = np.arange(len(mids))[None, :] < np.arange(1, len(ends) + 1)[:, None]
    return np.where(skipped, d, 0.0).max(axis=1)


def simplify_route(points_en_m: ArrayLike, leg_clear: Callable[[np.ndarray, np.ndarray], bool],
                   tolerance_m: float) -> np.ndarray:
    """The points (start first, target last) with every point dropped that a straight leg can
    replace: from each kept point, the farthest point such that every point skipped lies within
    ``tolerance_m`` of the straight leg and ``leg_clear(a, b)`` holds for it. The start and the
    target are always kept; ``tolerance_m = 0`` keeps everything."""
    pts = np.atleast_2d(np.asarray(points_en_m, dtype=float))
    if tolerance_m <= 0 or len(pts) <= 2:
        return pts
    kept = [0]
    i = 0
    while i < len(pts) - 1:
        j = i + 1
        if i + 2 < len(pts):
            close = _farthest_skipped(pts, i) <= tolerance_m
            for k in range(len(pts) - 1, i + 1, -1):
                if close[k - i - 2] and leg_clear(pts[i], pts[k]):
                    j = k
                    break
        kept.append(j)
        i = j
    return pts[kept]


def mission_from_route(frame: LocalFrame, route_en_m: ArrayLike, *, altitude_m: float,
                       loiter_radius_m: float, target_alt_m: float | None = None,
                       acceptance_radius_m: float = 0.0, autopilot: str = "ardupilot",
                       coded_points: int | None = None) -> Mission:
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
    acceptance = float(min(max(round(acceptance_radius_m), 0), 255))
    first = len(items)
    for la, lo in zip(lat[:-1], lon[:-1]):
        items.append(MissionItem.waypoint(len(items), float(la), float(lo), altitude_m, acceptance))
    items.append(MissionItem.loiter(len(items), float(lat[-1]), float(lon[-1]),
                                    altitude_m if target_alt_m is None else target_alt_m,
                                    float(round(loiter_radius_m))))
    return Mission(items=tuple(items), first_seq=first, route_en_m=points,
                   coded_points=len(points) if coded_points is None else coded_points)
