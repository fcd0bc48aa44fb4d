"""From the world model to a planning problem, and from a plan back to a route in metres.

The planner works in map units (``unit_m`` metres each, kilometres by default) in the local frame
around home. Moving threats are predicted to where they will be when the vehicle passes them: the
time to reach a threat's along-track position at the vehicle's ground speed, plus the age of the
observation, capped at the horizon (two fixed-point passes, since the encounter point moves with
the threat). Every threat is planned ``margin_m`` larger than reported, for the turns. Nothing
beyond the planning area (``limits.area_km`` from home) is planned with.

A vehicle inside a threat (as planned: with the margin) has no feasible path from where it is. The
problem then starts at its **way out** (:func:`way_out`): the shortest way out of every threat it is
in, or among ways out at most 25 % longer the one with the shortest way onwards to the target. The
mission flies there first, then onwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.zones import blocked as zone_blocked
from lavlink.bridge.zones import planned_zones, route_enters_zone, target_problem
from lavlink.bridge.zones import way_out as zone_way_out
from lavlink.bridge.world import ThreatTrack, World
from lavlink.foundations.geo import LocalFrame
from lavlink.plan.scenario import PlannerSettings, Scenario, Threat

if TYPE_CHECKING:
    from lavlink.plan import PlanResult

MIN_SPEED_MPS = 1.0
ESCAPE_STEPS = 8                 # threats a way out may have to leave one after the other
ESCAPE_CLEARANCE = 1.001         # a way out lies this fraction of a radius beyond the edge (plus 1 m)
ESCAPE_DIRECTIONS = 72           # directions tried for a way out (every 5 degrees)


@dataclass(frozen=True)
class PlanningProblem:
    """What one planning cycle plans, and what it was made from."""

    scenario: Scenario            # map units; start = the vehicle (or its way out), threats as predicted
    home: LocalFrame
    unit_m: float
    keys: tuple[str, ...]         # threat keys, in the scenario's order
    speed_mps: float
    vehicle_en_m: tuple[float, float] | None = None   # the vehicle, when the start is its way out

    @property
    def escaping(self) -> bool:
        return self.vehicle_en_m is not None


def ground_speed(world: World, fallback_mps: float) -> float:
    v = world.vehicle
    speed = 0.0 if v is None else math.hypot(v.vel_north_mps, v.vel_east_mps)
    return speed if speed >= MIN_SPEED_MPS else fallback_mps


def predicted_en(track: ThreatTrack, home: LocalFrame, start_en: np.ndarray, target_en: np.ndarray,
                 speed_mps: float, now_s: float, horizon_s: float) -> np.ndarray:
    """Where a threat will be when the vehicle, flying straight at ``speed_mps``, passes it."""
    here = home.point_en(track.lat_deg, track.lon_deg)
    if not track.moving:
        return here
    velocity = np.array([track.vel_east_mps, track.vel_north_mps])
    line = target_en - start_en
    u = line / max(float(np.hypot(*line)), 1e-9)
    age = max(0.0, now_s - track.stamp_s)
    at = here + velocity * age
    for _ in range(2):
        t = min(max(float((at - start_en) @ u), 0.0) / speed_mps, horizon_s)
        at = here + velocity * min(age + t, horizon_s)
    return at


def _exit_along(p: np.ndarray, d: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> float:
    """How far along the unit direction ``d`` from ``p`` the first point outside every disc lies
    (inf if it takes more than :data:`ESCAPE_STEPS` discs)."""
    t = 0.0
    for _ in range(ESCAPE_STEPS):
        q = p + t * d
        rel = centres - q
        inside = np.hypot(*rel.T) < radii
        if not inside.any():
            return t
        # the far intersection of the ray with each disc it is in
        along = rel[inside] @ d
        far = along + np.sqrt(np.maximum(radii[inside] ** 2 - (np.hypot(*rel[inside].T) ** 2 - along ** 2), 0.0))
        t += float(far.max()) * ESCAPE_CLEARANCE + 1.0
    return math.inf


def way_out(start: np.ndarray, centres: np.ndarray, radii: np.ndarray, target: np.ndarray | None = None
            ) -> np.ndarray | None:
    """Where the vehicle leaves the threats it is in: the shortest way out (out of one disc: straight
    away from its centre) or, among ways out at most 25 % longer, the one that leaves the shortest
    way onwards to ``target``. None if no way out leaves within :data:`ESCAPE_STEPS` discs."""
    p = np.asarray(start, dtype=float)
    angles = np.linspace(0.0, 2 * math.pi, ESCAPE_DIRECTIONS, endpoint=False)
    dirs = np.column_stack([np.cos(angles), np.sin(angles)])
    # refine round the nearest centre's radial direction, the exact shortest way out of one disc
    k = int(np.argmin(np.hypot(*(centres - p).T) - radii))
    radial = p - centres[k]
    if float(np.hypot(*radial)) > 1e-9:
        dirs = np.vstack([radial / np.hypot(*radial), dirs])
    lengths = np.array([_exit_along(p, d, centres, radii) for d in dirs])
    shortest = float(lengths.min())
    if not math.isfinite(shortest):
        return None
    ok = lengths <= shortest * 1.25 + 1.0
    points = p + lengths[ok, None] * dirs[ok]
    if target is None:
        return p + shortest * dirs[int(np.argmin(lengths))]
    onwards = lengths[ok] + np.hypot(*(np.asarray(target, dtype=float) - points).T)
    return points[int(np.argmin(onwards))]


def missing_input(world: World) -> str | None:
    """What the world still lacks to be planned ("home position", "vehicle position", "target"), or None."""
    if world.home is None:
        return "home position"
    if world.vehicle is None:
        return "vehicle position"
    if world.target is None:
        return "target"
    return None


def build_problem(world: World, config: BridgeConfig, now_s: float) -> PlanningProblem | str:
    """The problem for the current world, or why there is none yet."""
    if (missing := missing_input(world)) is not None:
        return f"no {missing}"
    assert world.home is not None and world.vehicle is not None and world.target is not None
    home, unit = world.home, config.planner.unit_m
    area_m = config.limits.area_km * 1000.0
    for what, lat, lon in (("vehicle", world.vehicle.lat_deg, world.vehicle.lon_deg),
                           ("target", world.target.lat_deg, world.target.lon_deg)):
        if (away := float(home.distance_m(lat, lon))) > area_m:
            return (f"the {what} ({lat:.6f}, {lon:.6f}) is {away / 1000:.0f} km from home, beyond the planning "
                    f"area (limits.area_km = {config.limits.area_km:g})")
    vehicle = home.point_en(world.vehicle.lat_deg, world.vehicle.lon_deg)
    target = home.point_en(world.target.lat_deg, world.target.lon_deg)
    if float(np.hypot(*(target - vehicle))) < 1.0:
        return "at the target"
    speed = ground_speed(world, config.replan.speed_mps)
    tracks = [t for t in world.threats if float(home.distance_m(t.lat_deg, t.lon_deg)) <= area_m]
    centres = np.array([predicted_en(t, home, vehicle, target, speed, now_s, config.replan.horizon_s)
                        for t in tracks]).reshape(-1, 2)
    radii = np.array([t.radius_m + config.planner.margin_m for t in tracks])
    # zones (lavlink.bridge.zones): grown by the margin like the threats, in map units
    zones, _ = planned_zones(world, home, unit, config.planner.margin_m, area_m)
    if (refused := target_problem(zones, target / unit)) is not None:
        return refused
    start, escape = vehicle, None
    if zones and ((np.hypot(*(centres - vehicle).T) < radii).any() or zone_blocked(zones, vehicle / unit)):
        out = zone_way_out(vehicle / unit, centres / unit, radii / unit, zones, target / unit, area_m / unit)
        if out is None:
            return "the vehicle is inside threats or zones with no way out"
        start, escape = out * unit, (float(vehicle[0]), float(vehicle[1]))
    elif (np.hypot(*(centres - vehicle).T) < radii).any():
        out = way_out(vehicle, centres, radii, target)
        if out is None:
            return "the vehicle is inside overlapping threats with no way out"
        start, escape = out, (float(vehicle[0]), float(vehicle[1]))
    threats = [Threat(id=i + 1, position=(float(c[0] / unit), float(c[1] / unit)), radius=float(r / unit),
                      degree=t.degree) for i, (t, c, r) in enumerate(zip(tracks, centres, radii))]
    p = config.planner
    scenario = Scenario(name="bridge", start=(start[0] / unit, start[1] / unit),
                        target=(target[0] / unit, target[1] / unit), threats=tuple(threats), units_m=unit,
                        planner=PlannerSettings(n=p.n, method=p.method, evaluations=p.evaluations,
                                                seed=p.seed, k=p.k), zones=zones)
    return PlanningProblem(scenario=scenario, home=home, unit_m=unit, keys=tuple(t.key for t in tracks),
                           speed_mps=speed, vehicle_en_m=escape)


def distance_to_polyline(point: np.ndarray, polyline: np.ndarray) -> float:
    """The distance from ``point`` to the polyline (k >= 2 points; one point: the distance to it)."""
    polyline = np.atleast_2d(polyline)
    if len(polyline) == 1:
        return float(np.hypot(*(polyline[0] - point)))
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
    return float(np.min(np.hypot(*(a + t[:, None] * ab - point).T)))


def route_clear(problem: PlanningProblem, route_en_m: np.ndarray) -> bool:
    """Whether a route (east/north metres, the vehicle's position first) keeps out of every threat
    as the planner sees them (``margin_m`` larger, moving ones where the vehicle will meet them)
    and, leg by leg, out of every no-fly zone and inside the operating area (with the margin).
    Every upload path asks this one question."""
    route = np.atleast_2d(np.asarray(route_en_m, dtype=float))
    for t in problem.scenario.threats:
        centre = np.asarray(t.position, dtype=float) * problem.unit_m
        if distance_to_polyline(centre, route) < t.radius * problem.unit_m:
            return False
    return not problem.scenario.zones or route_enters_zone(problem.scenario.zones, route / problem.unit_m) is None


def start_en_m(problem: PlanningProblem) -> np.ndarray:
    """Where the vehicle was when the problem was made, east/north metres."""
    if problem.vehicle_en_m is not None:
        return np.asarray(problem.vehicle_en_m, dtype=float)
    return np.asarray(problem.scenario.start, dtype=float) * problem.unit_m


def route_en_m(problem: PlanningProblem, result: PlanResult) -> np.ndarray:
    """The plan's waypoints after the vehicle, in east/north metres (the last is the target); a
    way out of a threat comes first."""
    route = np.asarray(result.waypoints[1:], dtype=float) * problem.unit_m
    if problem.vehicle_en_m is not None:
        route = np.vstack([np.asarray(problem.scenario.start, dtype=float) * problem.unit_m, route])
    return route
