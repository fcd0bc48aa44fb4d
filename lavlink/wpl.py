"""Planned paths as QGC WPL 110 mission files (QGroundControl, Mission Planner, MAVProxy ``wp load``).

Map units become metres east/north of the scenario's origin (``units_m`` each) and then WGS-84 with
pymap3d's ENU→geodetic conversion. Line 0 is home (the origin), as ArduPilot and MAVProxy expect;
the coded waypoints are NAV_WAYPOINTs at the cruise altitude above home, and the plan ends in a
LOITER_UNLIM at the target so that the vehicle holds there.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pymap3d
from numpy.typing import ArrayLike

from lavlink.scenario import Origin, Scenario, ScenarioError

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3


def map_to_geodetic(points: ArrayLike, origin: Origin, units_m: float) -> np.ndarray:
    """(lat_deg, lon_deg) of map points (..., 2) whose (0, 0) is ``origin``."""
    p = np.asarray(points, dtype=float) * units_m
    lat, lon, _ = pymap3d.enu2geodetic(p[..., 0], p[..., 1], 0.0, origin.lat_deg, origin.lon_deg,
                                       origin.alt_m)
    return np.stack([np.asarray(lat), np.asarray(lon)], axis=-1)


def wpl_text(scenario: Scenario, waypoints: ArrayLike, *, source: str = "<scenario>",
             loiter_radius_m: float = 150.0, acceptance_radius_m: float = 0.0) -> str:
    """The QGC WPL 110 text of a plan: home, waypoints ``W_1..W_n``, then a loiter at the target.

    ``waypoints`` are the plan's (n+2, 2) map points, start and target included; the start is where
    the vehicle already is, so it is not an item.
    """
    if scenario.origin is None:
        raise ScenarioError(source, "scenario.origin", "an origin {lat, lon, alt} for geodetic output")
    wp = np.asarray(waypoints, dtype=float)
    geo = map_to_geodetic(wp[1:], scenario.origin, scenario.units_m)
    alt = scenario.altitude_m
    o = scenario.origin
    rows = [(MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0, o.lat_deg, o.lon_deg, o.alt_m)]
    for lat, lon in geo[:-1]:
        rows.append((MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_NAV_WAYPOINT, 0.0, acceptance_radius_m, 0.0,
                     lat, lon, alt))
    lat, lon = geo[-1]
    rows.append((MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_NAV_LOITER_UNLIM, 0.0, 0.0, loiter_radius_m,
                 lat, lon, alt))
    lines = ["QGC WPL 110"]
    for i, (frame, cmd, p1, p2, p3, lat, lon, alt) in enumerate(rows):
        current = 1 if i == 0 else 0
        lines.append(f"{i}\t{current}\t{frame}\t{cmd}\t{p1:.6f}\t{p2:.6f}\t{p3:.6f}\t0.000000\t"
                     f"{lat:.8f}\t{lon:.8f}\t{alt:.6f}\t1")
    return "\n".join(lines) + "\n"


def write_wpl(path: str | Path, scenario: Scenario, waypoints: ArrayLike, **kwargs: float) -> Path:
    """Write :func:`wpl_text` to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(wpl_text(scenario, waypoints, **kwargs))  # type: ignore[arg-type]
    return path
