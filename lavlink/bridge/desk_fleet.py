"""The fleet in a status answer: one LAV_VEHICLE_STATUS per vehicle, sans-IO like the desk.

A status request (LAV_STATUS_REQUEST) is answered with LAV_STATUS (the bridge, and for old tools
its first vehicle), then one :class:`VehicleItem` per vehicle by system id, then the recent cycles
and the counters. Each item is what an operator of several vehicles scans first: which autopilot, which
mode, how old its position is, the plan it flies, its last cycle, and the smallest predicted
separation of its plan to another vehicle.

A plan request (LAV_PLAN_REQUEST) is answered with each vehicle's route as LAV_PLAN_POINTs
(:func:`plan_points`): what the MAVProxy module draws, one line per vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from lavlink.bridge.reports import nearest, separation_fields
from lavlink.bridge.world import World
from lavlink.mavlink.items import deg_to_e7
from lavlink.mavlink.lav_codes import AUTOPILOT_UNKNOWN
from lavlink.mission.landing import route_items


@dataclass(frozen=True)
class VehicleView:
    """One vehicle as the bridge holds it, gathered for a status answer."""

    system: int
    link: int | None              # index of its vehicle link (None: not heard yet)
    world: World
    stats: Any                    # its BridgeStats snapshot
    last_good: Any                # its plan in force (a CycleOutcome), or None
    lost: bool
    priority: int
    altitude_m: float
    predicted: tuple[Any, ...] = ()          # the world thread's latest re-prediction (Separations) ...
    predicted_s: float | None = None         # ... made then (None: not yet)


@dataclass(frozen=True)
class VehicleItem:
    """LAV_VEHICLE_STATUS: one vehicle of a status answer."""

    target: tuple[int, int]
    request_id: int
    index: int
    count: int
    system: int
    link: int                     # 1-based; 0: not heard yet
    autopilot: int
    custom_mode: int
    lost: bool
    heartbeat_age_s: float
    position_valid: bool
    position_age_s: float
    lat_deg: float
    lon_deg: float
    rel_alt_m: float
    ground_speed_mps: float
    mission_current: int
    state: int
    plan_cycle: int
    plan_items: int
    plan_cost: float
    last_cycle: int
    last_cycle_age_s: float
    separation_m: float
    separation_system: int
    separation_s: float
    separation_required_m: float
    priority: int
    altitude_m: float
    target_valid: bool
    target_lat_deg: float
    target_lon_deg: float
    cycles: int
    uploads_accepted: int
    uploads_failed: int
    mission_restores: int


def vehicle_items(views: list[VehicleView], target: tuple[int, int], request_id: int, now_s: float,
                  ended: dict[int, float]) -> list[VehicleItem]:
    """The answer's vehicle items, by system id (``ended``: when each cycle ended, by cycle)."""
    out = []
    views = sorted(views, key=lambda v: v.system)
    for i, view in enumerate(views):
        w, s, good = view.world, view.stats, view.last_good
        v = w.vehicle
        last = s.outcomes[-1] if s.outcomes else None
        # the latest re-prediction from the fixes (fresher than the plan, and it covers vehicles
        # that planned after this plan was made: none when no vehicle is within reach); before the
        # first, the plan in force's certificate. Times from now
        sep, made_s = None, None
        if view.predicted_s is not None:
            sep, made_s = nearest(view.predicted), view.predicted_s
        elif good is not None:
            sep, made_s = nearest(good.separation), good.job.queued_s
        dist, system, at, required = separation_fields(sep)
        if sep is not None and made_s is not None:
            at = max(0.0, at - (now_s - made_s))
        out.append(VehicleItem(
            target=target, request_id=request_id, index=i, count=len(views), system=view.system,
            link=view.link + 1 if view.link is not None else 0,
            autopilot=w.vehicle_autopilot if w.vehicle_autopilot is not None else AUTOPILOT_UNKNOWN,
            custom_mode=w.vehicle_mode or 0, lost=view.lost,
            heartbeat_age_s=now_s - w.heartbeat_s if w.heartbeat_s is not None else math.nan,
            position_valid=v is not None, position_age_s=now_s - v.stamp_s if v else math.nan,
            lat_deg=v.lat_deg if v else 0.0, lon_deg=v.lon_deg if v else 0.0, rel_alt_m=v.rel_alt_m if v else 0.0,
            ground_speed_mps=math.hypot(v.vel_north_mps, v.vel_east_mps) if v else math.nan,
            mission_current=w.mission_current if w.mission_current is not None else -1, state=int(s.state),
            plan_cycle=good.job.cycle if good is not None else 0,
            plan_items=len(good.mission.items) if good is not None and good.mission is not None else 0,
            plan_cost=float(good.result.cost) if good is not None and good.result is not None else math.nan,
            last_cycle=last.job.cycle if last is not None else 0,
            last_cycle_age_s=now_s - ended.get(last.job.cycle, last.job.queued_s) if last is not None else math.nan,
            separation_m=dist, separation_system=system, separation_s=at, separation_required_m=required,
            priority=view.priority, altitude_m=view.altitude_m, target_valid=w.target is not None,
            target_lat_deg=w.target.lat_deg if w.target else 0.0, target_lon_deg=w.target.lon_deg if w.target else 0.0,
            cycles=s.cycles, uploads_accepted=s.uploads_accepted, uploads_failed=s.uploads_failed,
            mission_restores=s.mission_restores))
    return out


def vehicle_message(a: VehicleItem, mav: Any) -> Any:
    ts, tc = a.target
    f = float
    return mav.MAVLink_lav_vehicle_status_message(
        ts, tc, a.request_id & 0xFFFF, a.index, a.count, a.system, a.link, a.autopilot & 0xFF,
        a.custom_mode & 0xFFFFFFFF, int(a.lost), f(a.heartbeat_age_s), int(a.position_valid), f(a.position_age_s),
        deg_to_e7(a.lat_deg), deg_to_e7(a.lon_deg), f(a.rel_alt_m), f(a.ground_speed_mps),
        max(-1, min(a.mission_current, 0x7FFF)), max(a.state, 0), a.plan_cycle, min(a.plan_items, 0xFFFF),
        f(a.plan_cost), a.last_cycle, f(a.last_cycle_age_s), f(a.separation_m), a.separation_system,
        f(a.separation_s), f(a.separation_required_m), max(-0x8000, min(a.priority, 0x7FFF)), f(a.altitude_m),
        int(a.target_valid), deg_to_e7(a.target_lat_deg), deg_to_e7(a.target_lon_deg), a.cycles & 0xFFFFFFFF,
        a.uploads_accepted & 0xFFFFFFFF, a.uploads_failed & 0xFFFFFFFF, a.mission_restores & 0xFFFFFFFF)


@dataclass(frozen=True)
class PlanPointItem:
    """LAV_PLAN_POINT: one point of one vehicle's route (count 0: no vehicle has a plan)."""

    target: tuple[int, int]
    request_id: int
    index: int
    count: int
    vehicle: int = 0
    cycle: int = 0
    seq: int = 0
    points: int = 0
    lat_deg: float = 0.0
    lon_deg: float = 0.0

    def to_mavlink(self, mav: Any) -> Any:
        return mav.MAVLink_lav_plan_point_message(*self.target, self.request_id & 0xFFFF, self.index, self.count,
                                                  self.vehicle, self.cycle & 0xFFFFFFFF, self.seq, self.points,
                                                  deg_to_e7(self.lat_deg), deg_to_e7(self.lon_deg))


def route_of(good: Any) -> list[tuple[float, float]]:
    """(lat, lon) of a plan in force: the vehicle where it was planned, then its route's items."""
    if good is None or good.mission is None or not good.on_vehicle:
        return []
    vehicle = good.job.world.vehicle
    start = [(vehicle.lat_deg, vehicle.lon_deg)] if vehicle is not None else []
    return start + [(it.lat_deg, it.lon_deg) for it in route_items(good.mission)]


def plan_points(views: list[VehicleView], target: tuple[int, int], request_id: int,
                vehicle: int = 0) -> list[PlanPointItem]:
    """The answer to a LAV_PLAN_REQUEST for ``vehicle`` (0: every vehicle), by system id."""
    routes = [(v.system, v.last_good.job.cycle, route_of(v.last_good))
              for v in sorted(views, key=lambda v: v.system) if vehicle in (0, v.system) and v.last_good is not None]
    routes = [(system, cycle, pts) for system, cycle, pts in routes if pts]
    count = sum(len(pts) for _, _, pts in routes)
    if not count:
        return [PlanPointItem(target, request_id, 0, 0)]
    out: list[PlanPointItem] = []
    for system, cycle, pts in routes:
        first = len(out)
        out += [PlanPointItem(target, request_id, first + i, count, system, cycle, i, len(pts), lat, lon)
                for i, (lat, lon) in enumerate(pts)]
    return out
