"""From the world model to a planning problem, and from a plan back to a route in metres.

The planner works in map units (``unit_m`` metres each, kilometres by default) in the local frame
around home. Moving threats are predicted to where they will be when the vehicle passes them: the
time to reach a threat's along-track position at the vehicle's ground speed, plus the age of the
observation, capped at the horizon (two fixed-point passes, since the encounter point moves with
the threat). Every threat is planned ``margin_m`` larger than reported, for the turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.world import ThreatTrack, World
from lavlink.geo import LocalFrame
from lavlink.plan import PlanResult
from lavlink.scenario import PlannerSettings, Scenario, Threat

MIN_SPEED_MPS = 1.0


@dataclass(frozen=True)
class PlanningProblem:
    """What one planning cycle plans, and what it was made from."""

    scenario: Scenario            # map units; start = the vehicle, threats as predicted
    home: LocalFrame
    unit_m: float
    keys: tuple[str, ...]         # threat keys, in the scenario's order
    speed_mps: float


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


def build_problem(world: World, config: BridgeConfig, now_s: float) -> PlanningProblem | str:
    """The problem for the current world, or why there is none yet."""
    if world.home is None:
        return "no home position"
    if world.vehicle is None:
        return "no vehicle position"
    if world.target is None:
        return "no target"
    home, unit = world.home, config.planner.unit_m
    start = home.point_en(world.vehicle.lat_deg, world.vehicle.lon_deg)
    target = home.point_en(world.target.lat_deg, world.target.lon_deg)
    if float(np.hypot(*(target - start))) < 1.0:
        return "at the target"
    speed = ground_speed(world, config.replan.speed_mps)
    threats = []
    for i, track in enumerate(world.threats):
        at = predicted_en(track, home, start, target, speed, now_s, config.replan.horizon_s) / unit
        threats.append(Threat(id=i + 1, position=(float(at[0]), float(at[1])),
                              radius=(track.radius_m + config.planner.margin_m) / unit, degree=track.degree))
    p = config.planner
    scenario = Scenario(name="bridge", start=(start[0] / unit, start[1] / unit),
                        target=(target[0] / unit, target[1] / unit), threats=tuple(threats), units_m=unit,
                        planner=PlannerSettings(n=p.n, method=p.method, evaluations=p.evaluations,
                                                seed=p.seed, k=p.k))
    return PlanningProblem(scenario=scenario, home=home, unit_m=unit,
                           keys=tuple(t.key for t in world.threats), speed_mps=speed)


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
    as the planner sees them: ``margin_m`` larger, moving ones where the vehicle will meet them.
    Every upload path asks this one question."""
    route = np.atleast_2d(np.asarray(route_en_m, dtype=float))
    for t in problem.scenario.threats:
        centre = np.asarray(t.position, dtype=float) * problem.unit_m
        if distance_to_polyline(centre, route) < t.radius * problem.unit_m:
            return False
    return True


def start_en_m(problem: PlanningProblem) -> np.ndarray:
    """Where the vehicle was when the problem was made, east/north metres."""
    return np.asarray(problem.scenario.start, dtype=float) * problem.unit_m


def route_en_m(problem: PlanningProblem, result: PlanResult) -> np.ndarray:
    """The plan's waypoints after the start, in east/north metres (the last is the target)."""
    return np.asarray(result.waypoints[1:], dtype=float) * problem.unit_m
