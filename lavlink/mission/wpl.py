"""Planned paths as QGC WPL 110 mission files (QGroundControl, Mission Planner, MAVProxy ``wp load``).

Map units become metres east/north of the scenario's origin (``units_m`` each), then WGS-84 through
:class:`lavlink.foundations.geo.LocalFrame`. The items are those the bridge uploads (:mod:`lavlink.mission.route`):
home at line 0, as ArduPilot and MAVProxy expect, NAV_WAYPOINTs at the cruise altitude above home,
and a LOITER_UNLIM at the target.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.items import format_wpl
from lavlink.mission.route import mission_from_route
from lavlink.plan.scenario import Scenario, ScenarioError


def plan_wpl_text(scenario: Scenario, waypoints: ArrayLike, *, source: str = "<scenario>",
             loiter_radius_m: float = 150.0, acceptance_radius_m: float = 0.0) -> str:
    """The QGC WPL 110 text of a plan whose (n+2, 2) map waypoints include start and target.

    The start is where the vehicle already is, so it is not an item.
    """
    if scenario.origin is None:
        raise ScenarioError(source, "scenario.origin", "an origin {lat, lon, alt} for geodetic output")
    o = scenario.origin
    route = np.asarray(waypoints, dtype=float)[1:] * scenario.units_m
    mission = mission_from_route(LocalFrame(o.lat_deg, o.lon_deg, o.alt_m), route,
                                 altitude_m=scenario.altitude_m, loiter_radius_m=loiter_radius_m,
                                 acceptance_radius_m=acceptance_radius_m, autopilot="ardupilot")
    home, *rest = mission.items
    return format_wpl([replace(home, current=1), *rest])   # MAVProxy marks home current


def write_plan_wpl(path: str | Path, scenario: Scenario, waypoints: ArrayLike, **kwargs: float) -> Path:
    """Write :func:`plan_wpl_text` of a scenario's planned path to ``path`` (mission items of any
    kind: :func:`lavlink.mavlink.items.write_wpl`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(plan_wpl_text(scenario, waypoints, **kwargs))  # type: ignore[arg-type]
    return path
