"""When to replan: the changes of the world that matter to the plan in force.

A change matters when it could change the best route: the target or home moved; a threat appeared,
vanished, moved or grew by more than a threshold within its influence distance (3 R, as the prior
space uses) of the route or of the straight line to the target; a moving threat is now predicted
to cross the route; the zones changed; or the vehicle has left its route.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.problem import distance_to_polyline, ground_speed, predicted_en
from lavlink.bridge.world import Target, ThreatTrack, World, ZoneTrack
from lavlink.foundations.geo import LocalFrame
from lavlink.plan.prior import INFLUENCE_RADII   # a threat that cannot shape the search space cannot trigger a replan


@dataclass(frozen=True, eq=False)
class PlanBasis:
    """The plan in force and what it was made from."""

    home: LocalFrame
    target: Target
    threats: tuple[ThreatTrack, ...]
    route_en_m: np.ndarray        # (k, 2): the vehicle's position when planned, then the route
    zones: tuple[ZoneTrack, ...] = ()


def point_ahead(polyline: np.ndarray, here: np.ndarray, distance_m: float) -> np.ndarray:
    """The point ``distance_m`` along ``polyline`` beyond ``here``'s projection onto it (clamped)."""
    seg = np.diff(polyline, axis=0)
    lengths = np.hypot(*seg.T)
    along = np.concatenate([[0.0], np.cumsum(lengths)])
    t = np.clip(np.einsum("ij,ij->i", here - polyline[:-1], seg) / np.maximum(lengths**2, 1e-12), 0, 1)
    nearest = int(np.argmin(np.hypot(*(polyline[:-1] + t[:, None] * seg - here).T)))
    d = min(along[nearest] + t[nearest] * lengths[nearest] + distance_m, along[-1])
    i = int(np.clip(np.searchsorted(along, d) - 1, 0, len(seg) - 1))
    return polyline[i] + seg[i] * (d - along[i]) / max(lengths[i], 1e-12)


def replan_reasons(basis: PlanBasis | None, world: World, config: BridgeConfig, now_s: float) -> list[str]:
    """Why the plan in force should be replaced (empty: it should not)."""
    if world.home is None or world.vehicle is None or world.target is None:
        return []
    if basis is None:
        return ["initial"]
    if world.home != basis.home:
        return ["home moved"]
    reasons: list[str] = []
    home, moved_m = world.home, config.replan.moved_m
    target_en = home.point_en(world.target.lat_deg, world.target.lon_deg)
    shift_m = float(np.hypot(*(target_en - home.point_en(basis.target.lat_deg, basis.target.lon_deg))))
    same_place = (world.target.lat_deg, world.target.lon_deg) == (basis.target.lat_deg, basis.target.lon_deg)
    # "not <=": a target beyond the frame's range is NaN metres away, and a move from there is a move
    if ((not same_place and not shift_m <= moved_m)
            or abs(world.target.loiter_radius_m - basis.target.loiter_radius_m) > moved_m):
        reasons.append("target moved")
    vehicle_en = home.point_en(world.vehicle.lat_deg, world.vehicle.lon_deg)
    straight = np.vstack([vehicle_en, target_en])

    def near(track: ThreatTrack) -> bool:
        centre = home.point_en(track.lat_deg, track.lon_deg)
        reach = INFLUENCE_RADII * track.radius_m
        return (distance_to_polyline(centre, basis.route_en_m) < reach
                or distance_to_polyline(centre, straight) < reach)

    old = {t.key: t for t in basis.threats}
    new = {t.key: t for t in world.threats}
    if any(near(new[k]) for k in new.keys() - old.keys()):
        reasons.append("threat added")
    if any(near(old[k]) for k in old.keys() - new.keys()):
        reasons.append("threat removed")
    for key in new.keys() & old.keys():
        a, b = old[key], new[key]
        shift = float(np.hypot(*(home.point_en(b.lat_deg, b.lon_deg) - home.point_en(a.lat_deg, a.lon_deg))))
        if (shift > moved_m or abs(b.radius_m - a.radius_m) > moved_m) and (near(a) or near(b)):
            reasons.append("threat moved")
            break
    speed = ground_speed(world, config.replan.speed_mps)
    for track in world.threats:
        if track.moving:
            at = predicted_en(track, home, vehicle_en, target_en, speed, now_s, config.replan.horizon_s)
            if distance_to_polyline(at, basis.route_en_m) < track.radius_m:
                reasons.append("threat crosses route")
                break
    if distance_to_polyline(vehicle_en, basis.route_en_m) > config.replan.off_route_m:
        reasons.append("off route")
    if world.zones != basis.zones:      # zones change seldom, and an operating area reaches everywhere
        reasons.append("zones changed")
    return reasons
