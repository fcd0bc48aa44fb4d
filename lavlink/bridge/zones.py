"""Zones in the bridge: from the vehicle's geofence and from operators (LAV_ZONE), validated, to the
planner's map frame, and out of them.

Where zones come from:

- **The vehicle's geofence** (:func:`fence_zones`): every fence item ArduPilot and PX4 use.
  ``MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION``/``_INCLUSION`` items come in runs, one per
  vertex, each saying the polygon's vertex count in param1 (ArduPilot's
  ``AC_PolyFence_loader``, PX4's ``geofence``); ``MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION`` is an
  operating area; ``MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION`` stays a threat circle, as before
  (:func:`lavlink.bridge.ingest.fence_threats`); ``MAV_CMD_NAV_FENCE_RETURN_POINT`` is not a zone.
- **Operators** (:class:`ZoneAssembler`): LAV_ZONE parts of up to 16 vertices, assembled per
  (sender, zone_id) until every vertex arrived (parts may come in any order, twice), then added.

Every zone is checked (:func:`zone_problem`): a simple polygon of 3 to ``zones.max_vertices``
finite vertices that do not cross, within the planning area (``limits.area_km`` from home), at most
``zones.max_count`` zones, at most one operating area. A bad zone is refused with one line naming
it and what is wrong with it; it never changes the others.

Planning (:func:`planned_zones`): zones become :class:`lavlink.plan.zones.Zone`\\ s in the
planner's map units round home, grown by ``planner.margin_m`` like the threats. A vehicle inside a
no-fly zone or outside the operating area is led out by the shortest way (:func:`way_out`); a
target there is refused (:func:`target_problem`).

Sans-IO: functions of messages, worlds and the time.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lavlink.bridge.world import World, ZonePartHeld, ZoneRemove, ZonesClear, ZoneTrack, ZoneUpsert
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.dialects.lavlink_v20 import (
    LAV_ZONE_ACTION_ADD_PART,
    LAV_ZONE_ACTION_CLEAR_ALL,
    LAV_ZONE_ACTION_REMOVE,
    LAV_ZONE_KIND_EXCLUSION_CIRCLE,
    LAV_ZONE_KIND_EXCLUSION_POLYGON,
    LAV_ZONE_KIND_INCLUSION_CIRCLE,
    LAV_ZONE_KIND_INCLUSION_POLYGON,
    MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
)
from lavlink.plan.zones import Zone, inside_polygon, route_blocked_by, zone_problem

log = logging.getLogger(__name__)

PART_POINTS = 16                 # vertices in one LAV_ZONE part (the message's arrays)
ASSEMBLY_S = 30.0                # a zone whose parts have not all arrived after this is dropped
MAX_ASSEMBLIES = 64              # zones being assembled at once (the oldest is dropped)
MAX_RADIUS_M = 500_000.0
KINDS = {LAV_ZONE_KIND_EXCLUSION_POLYGON: (False, False), LAV_ZONE_KIND_INCLUSION_POLYGON: (True, False),
         LAV_ZONE_KIND_EXCLUSION_CIRCLE: (False, True), LAV_ZONE_KIND_INCLUSION_CIRCLE: (True, True)}


def kind_of(zone: ZoneTrack) -> int:
    """The LAV_ZONE_KIND of a zone."""
    if zone.radius_m > 0:
        return LAV_ZONE_KIND_INCLUSION_CIRCLE if zone.inclusion else LAV_ZONE_KIND_EXCLUSION_CIRCLE
    return LAV_ZONE_KIND_INCLUSION_POLYGON if zone.inclusion else LAV_ZONE_KIND_EXCLUSION_POLYGON


def describe(zone: ZoneTrack) -> str:
    what = "operating area" if zone.inclusion else "no-fly zone"
    shape = f"circle r {zone.radius_m:g} m" if zone.radius_m > 0 else f"{len(zone.vertices)} vertices"
    return f"{what} {zone.key} ({shape})"


# --- validation --------------------------------------------------------------------------------------

def _local(zone: ZoneTrack, frame: LocalFrame | None = None) -> Zone:
    """The zone in metres round ``frame`` (default: its first vertex or its centre)."""
    if zone.radius_m > 0:
        assert zone.centre is not None
        frame = frame or LocalFrame(*zone.centre)
        e, n = frame.to_enu(*zone.centre)
        return Zone(0, inclusion=zone.inclusion, centre=(float(e), float(n)), radius=zone.radius_m)
    lat, lon = np.array([v[0] for v in zone.vertices]), np.array([v[1] for v in zone.vertices])
    frame = frame or LocalFrame(float(lat[0]), float(lon[0]))
    e, n = frame.to_enu(lat, lon)
    return Zone(0, tuple(zip(np.asarray(e, dtype=float).tolist(), np.asarray(n, dtype=float).tolist())),
                inclusion=zone.inclusion)


def zone_problem_of(zone: ZoneTrack, world: World, area_km: float, max_vertices: int) -> str | None:
    """What is wrong with ``zone`` (a short phrase), or None: a simple polygon of 3 to
    ``max_vertices`` finite vertices (or a circle), on the earth, within the planning area (when
    home is known)."""
    points = [zone.centre] if zone.radius_m > 0 else list(zone.vertices)
    if zone.radius_m > 0 and not (math.isfinite(zone.radius_m) and 0 < zone.radius_m <= MAX_RADIUS_M):
        return f"a radius of {zone.radius_m:g} m (expected 0 < r <= {MAX_RADIUS_M:g})"
    if len(points) > max_vertices:
        return f"{len(points)} vertices (at most {max_vertices}: zones.max_vertices)"
    if not all(p is not None and math.isfinite(p[0]) and math.isfinite(p[1]) for p in points):
        return "a non-finite coordinate"
    if not all(-90.0 <= p[0] <= 90.0 and -180.0 <= p[1] <= 180.0 for p in points if p is not None):
        return "a latitude or longitude out of range"
    if world.home is not None:
        reach = max(float(world.home.distance_m(p[0], p[1])) for p in points if p is not None) + max(zone.radius_m, 0)
        if reach > area_km * 1000.0:
            return f"beyond the planning area ({area_km:g} km from home: limits.area_km)"
    problem = zone_problem(_local(zone), max_vertices=max_vertices)
    return None if problem is None else problem


def _count_problem(zone: ZoneTrack, world: World, max_count: int) -> str | None:
    if world.zone(zone.key) is None and len(world.zones) >= max_count:
        return f"too many zones (zones.max_count = {max_count})"
    if zone.inclusion and any(z.inclusion and z.key != zone.key for z in world.zones):
        other = next(z.key for z in world.zones if z.inclusion and z.key != zone.key)
        return f"a second operating area (the bridge plans with one: {other})"
    return None


# --- the vehicle's geofence ------------------------------------------------------------------------

def fence_zones(items: Sequence[Any], world: World, area_km: float, max_count: int, max_vertices: int,
                owner: int = 0) -> tuple[tuple[ZoneTrack, ...], list[str]]:
    """The zones of vehicle ``owner``'s downloaded geofence (keys ``fence:<owner>:<seq>``) and one
    line per item run refused (a bad polygon, a second operating area, beyond the limits). Exclusion
    circles are not here: they are threats."""
    zones: list[ZoneTrack] = []
    refused: list[str] = []
    i = 0
    items = list(items)
    while i < len(items):
        item = items[i]
        if item.command in (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION):
            count = int(item.param1) if math.isfinite(item.param1) and item.param1 >= 1 else 0
            # a polygon's items: consecutive, of one command, each saying the same vertex count
            # (how ArduPilot's AC_PolyFence_loader::validate_fence tells one polygon from the next)
            run = []
            for it in items[i:i + max(count, 1)]:
                if it.command != item.command or it.param1 != item.param1:
                    break
                run.append(it)
            if count < 3 or len(run) != count:
                refused.append(f"fence items {item.seq}..: a polygon of {count} vertices (param1), "
                               f"{len(run)} consecutive vertex items")
                i += max(len(run), 1)
                continue
            zone = ZoneTrack(key=f"fence:{owner}:{item.seq}", source="fence",
                             inclusion=item.command == MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                             vertices=tuple((it.lat_e7 / 1e7, it.lon_e7 / 1e7) for it in run))
            i += count
        elif item.command == MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION:
            zone = ZoneTrack(key=f"fence:{owner}:{item.seq}", source="fence", inclusion=True,
                             centre=(item.lat_e7 / 1e7, item.lon_e7 / 1e7), radius_m=float(item.param1))
            i += 1
        else:
            i += 1
            continue
        held = World(home=world.home, zones=tuple(zones))
        problem = zone_problem_of(zone, held, area_km, max_vertices) or _count_problem(zone, held, max_count)
        if problem is not None:
            refused.append(f"fence {describe(zone)}: {problem}")
            continue
        zones.append(zone)
    for line in refused:
        log.warning("%s: ignored", line)
    return tuple(zones), refused


FENCE_ID_OFFSET = 10             # MISSION_CURRENT's payload: seq, total, state, mode, mission_id, then fence_id


def fence_id_of(msg: Any) -> int:
    """MISSION_CURRENT.fence_id, read from the frame's payload: lavlink's pinned pymavlink (2.4.50)
    predates the field (MAVLink added mission_id, fence_id and rally_points_id as extensions), so its
    parser drops it. 0 when absent (MAVLink 1, ArduPilot, a truncated payload)."""
    fence_id = getattr(msg, "fence_id", None)
    if isinstance(fence_id, int):
        return fence_id
    try:
        buf = bytes(msg.get_msgbuf())
    except (AttributeError, TypeError):
        return 0
    if len(buf) < 10 or buf[0] != 0xFD:
        return 0
    payload = buf[10:10 + buf[1]].ljust(FENCE_ID_OFFSET + 4, b"\0")
    return int.from_bytes(payload[FENCE_ID_OFFSET:FENCE_ID_OFFSET + 4], "little")


def fence_changed(before: World, after: World) -> bool:
    """Whether the autopilot announced another geofence (MISSION_CURRENT.fence_id, which PX4
    sends — the CRC32 of its fence — and ArduPilot does not: GCS_MAVLINK::send_mission_current
    fills seq, total, mission_state and mission_mode only)."""
    return after.fence_id not in (None, 0) and after.fence_id != before.fence_id


# --- operators: LAV_ZONE -------------------------------------------------------------------------

@dataclass
class _Assembly:
    kind: int
    count: int
    radius_m: float
    vertices: dict[int, tuple[float, float]]
    since_s: float


class ZoneAssembler:
    """LAV_ZONE parts to world updates. Single-threaded (the ingestor's), sans-IO: the time is passed in.

    Its state, the zones being assembled, is bounded (:data:`MAX_ASSEMBLIES`, :data:`ASSEMBLY_S`)."""

    def __init__(self, area_km: float, max_count: int, max_vertices: int) -> None:
        self.area_km, self.max_count, self.max_vertices = area_km, max_count, max_vertices
        self._held: OrderedDict[tuple[int, int], _Assembly] = OrderedDict()

    def ingest(self, msg: Any, world: World, now_s: float) -> Any:
        """The update of one LAV_ZONE from ``msg.get_srcSystem()``; a reason (str) when refused."""
        sender = msg.get_srcSystem()
        key = f"lav:{sender}:{msg.zone_id}"
        for old in [k for k, a in self._held.items() if now_s - a.since_s > ASSEMBLY_S]:
            del self._held[old]
        if msg.action == LAV_ZONE_ACTION_CLEAR_ALL:
            for k in [k for k in self._held if k[0] == sender]:
                del self._held[k]
            return ZonesClear("lav", f"lav:{sender}:")
        if msg.action == LAV_ZONE_ACTION_REMOVE:
            self._held.pop((sender, msg.zone_id), None)
            return ZoneRemove(key)
        if msg.action != LAV_ZONE_ACTION_ADD_PART:
            return "unknown action"
        if msg.kind not in KINDS:
            return "unknown zone kind"
        inclusion, circle = KINDS[msg.kind]
        count, first, points = int(msg.count), int(msg.first), int(msg.points)
        if circle and count != 1:
            return "a circle has one vertex (its centre)"
        if not circle and count < 3:
            return f"{count} vertices (a polygon needs at least 3)"
        if count > self.max_vertices:
            return f"{count} vertices (at most {self.max_vertices}: zones.max_vertices)"
        if not (1 <= points <= PART_POINTS and 0 <= first and first + points <= count):
            return "part outside the zone's vertices"
        if circle and not (math.isfinite(msg.radius) and msg.radius > 0):
            return "radius out of range"
        vertices = {}
        for j in range(points):
            lat, lon = msg.lat[j], msg.lon[j]
            if not (isinstance(lat, int) and isinstance(lon, int)):
                return "position not integer degE7"
            vertices[first + j] = (lat / 1e7, lon / 1e7)
        slot = (sender, int(msg.zone_id))
        held = self._held.get(slot)
        if held is None or (held.kind, held.count) != (msg.kind, count):
            held = _Assembly(int(msg.kind), count, float(msg.radius), {}, now_s)
            self._held[slot] = held
            while len(self._held) > MAX_ASSEMBLIES:
                self._held.popitem(last=False)
        held.vertices.update(vertices)
        if len(held.vertices) < count:
            return ZonePartHeld(key, len(held.vertices), count)
        del self._held[slot]
        ordered = tuple(held.vertices[j] for j in range(count))
        zone = ZoneTrack(key=key, source="lav", inclusion=inclusion,
                         vertices=() if circle else ordered, centre=ordered[0] if circle else None,
                         radius_m=held.radius_m if circle else 0.0)
        problem = zone_problem_of(zone, world, self.area_km, self.max_vertices) or \
            _count_problem(zone, world, self.max_count)
        if problem is not None:
            return problem
        return ZoneUpsert(zone)


def zone_parts(zone_id: int, kind: int, points: Sequence[tuple[float, float]], radius_m: float = 0.0
               ) -> list[tuple[int, int, list[int], list[int]]]:
    """A zone's LAV_ZONE parts: (first, points, lat degE7[16], lon degE7[16])."""
    out = []
    for first in range(0, len(points), PART_POINTS):
        chunk = points[first:first + PART_POINTS]
        lat = [round(p[0] * 1e7) for p in chunk] + [0] * (PART_POINTS - len(chunk))
        lon = [round(p[1] * 1e7) for p in chunk] + [0] * (PART_POINTS - len(chunk))
        out.append((first, len(chunk), lat, lon))
    return out


# --- planning --------------------------------------------------------------------------------------

def planned_zones(world: World, home: LocalFrame, unit_m: float, margin_m: float, area_m: float
                  ) -> tuple[tuple[Zone, ...], tuple[str, ...]]:
    """The world's zones in the planner's map units round home, each grown by ``margin_m``; those
    reaching beyond the planning area are left out (ingestion refuses them once home is known)."""
    zones, keys = [], []
    for i, z in enumerate(world.zones):
        points = [z.centre] if z.radius_m > 0 else list(z.vertices)
        if any(p is None or float(home.distance_m(p[0], p[1])) > area_m for p in points):
            continue
        local = _local(z, home)
        zones.append(Zone(i + 1, tuple((x / unit_m, y / unit_m) for x, y in local.vertices), inclusion=z.inclusion,
                          margin=margin_m / unit_m, radius=z.radius_m / unit_m, name=z.key,
                          centre=None if local.centre is None else (local.centre[0] / unit_m, local.centre[1] / unit_m)))
        keys.append(z.key)
    return tuple(zones), tuple(keys)


def target_problem(zones: Sequence[Zone], target: np.ndarray) -> str | None:
    """Why a target (map units) cannot be planned to: inside a no-fly zone (its margin included)
    or outside the operating area; None if it can."""
    for z in zones:
        if z.contains((float(target[0]), float(target[1]))):
            where = "outside the operating area" if z.inclusion else f"inside the no-fly zone {z.name}"
            return f"the target is {where} (with planner.margin_m): refused"
    return None


#: a route is checked against the zones with their margins smaller by this fraction: the planner's
#: legs may touch a margin exactly (tangents to a corner), and the check runs in another frame
ROUTE_SLACK = 1e-9


def route_enters_zone(zones: Sequence[Zone], route: np.ndarray) -> Zone | None:
    """The first zone a route (map units, k >= 1 points) enters, checked leg by leg with the
    reference geometry (:func:`lavlink.plan.zones.route_blocked_by`); None if it is clear."""
    return route_blocked_by([z.with_margin(z.margin * (1 - ROUTE_SLACK)) for z in zones], route)


def blocked(zones: Sequence[Zone], point: np.ndarray) -> bool:
    return any(z.contains((float(point[0]), float(point[1]))) for z in zones)


WAY_OUT_DIRECTIONS = 72
WAY_OUT_STEPS = 400
WAY_OUT_CLEARANCE = 1.001


def way_out(start: np.ndarray, centres: np.ndarray, radii: np.ndarray, zones: Sequence[Zone],
            target: np.ndarray | None, reach: float) -> np.ndarray | None:
    """Where the vehicle (map units, inside a threat or a zone) leaves every threat circle and
    zone: along each of 72 directions (and towards the nearest edge of each zone it is in) the
    first free point, found by stepping and bisection; the shortest, or among those at most 25 %
    longer the one with the shortest way onwards to ``target``. None if none is free within
    ``reach``."""
    p = np.asarray(start, dtype=float)

    def free(q: np.ndarray) -> bool:
        if len(centres) and bool((np.hypot(*(centres - q).T) < radii).any()):
            return False
        return not blocked(zones, q)

    angles = np.linspace(0.0, 2 * math.pi, WAY_OUT_DIRECTIONS, endpoint=False)
    dirs = [np.array([math.cos(a), math.sin(a)]) for a in angles]
    for z in zones:
        if z.contains((float(p[0]), float(p[1]))) and not z.is_circle:
            v = np.asarray(z.vertices, dtype=float)
            w = np.roll(v, -1, axis=0)
            ab = w - v
            t = np.clip(((p - v) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-300), 0, 1)
            near = v + t[:, None] * ab
            k = int(np.argmin(np.hypot(*(near - p).T)))
            d = near[k] - p
            # across the nearest edge, or (only the margin holds the vehicle) away from it
            crossing = inside_polygon(p, v) != z.inclusion
            if float(np.hypot(*d)) > 1e-12:
                dirs.append(d / np.hypot(*d) * (1.0 if crossing else -1.0))
    step = reach / WAY_OUT_STEPS
    outs = []
    for d in dirs:
        prev = 0.0
        for s in range(1, WAY_OUT_STEPS + 1):
            t = s * step
            if free(p + t * d):
                lo, hi = prev, t
                for _ in range(30):
                    mid = (lo + hi) / 2
                    lo, hi = (lo, mid) if free(p + mid * d) else (mid, hi)
                t = hi * WAY_OUT_CLEARANCE + 1e-6 * reach
                if free(p + t * d):
                    outs.append((t, p + t * d))
                break
            prev = t
    if not outs:
        return None
    shortest = min(t for t, _ in outs)
    ok = [(t, q) for t, q in outs if t <= shortest * 1.25 + 1e-9 * reach]
    if target is None:
        return min(ok, key=lambda o: o[0])[1]
    return min(ok, key=lambda o: o[0] + float(np.hypot(*(np.asarray(target) - o[1]))))[1]
