"""The threat picture mirrored into the vehicle's geofence (``fence.mirror``; off by default).

GCSs draw the vehicle's geofence: QGroundControl and Mission Planner show exclusion circles on their
maps, but know nothing of LAV_THREAT. With ``fence.mirror = true`` the bridge uploads a fence made
of **the operator's own fence items, unchanged and first**, followed by one
``MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION`` per threat it plans around (LAV_THREAT and ADS-B; the
fence's own circles are already there) and the zones operators sent (LAV_ZONE): a polygon as its
run of ``MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION``/``_INCLUSION`` items, a circle as a circle
item. This changes what the autopilot enforces (README: breach actions on ArduPilot and PX4), so:

- a threat or no-fly zone that holds the vehicle (with ``MARGIN_M``), or an operating area that
  does not, is **not** mirrored: uploading it would put the vehicle in breach at once;
- the circles are the threats' radii, not the planner's larger ones (the margin is the planner's);
- the bridge never reads its own shapes back: :func:`strip_own` removes from a downloaded fence
  every exclusion circle equal (position in degE7, radius to 0.5 m) to one the mirror uploaded, and
  every polygon run equal (command and vertices in degE7) to one it uploaded;
- on stop the operator's fence is uploaded again, alone (:func:`restore_items`).

Sans-IO: the functions here build item lists and compare them; :class:`lavlink.bridge.desk_runtime.FenceMirrorRuntime`
downloads, uploads and restores.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from lavlink.bridge.world import FenceSet, ThreatTrack, World, ZoneTrack
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV_FRAME_GLOBAL_INT,
)
from lavlink.mavlink.items import MissionItem, MissionType, deg_to_e7
from lavlink.plan.zones import Zone

MARGIN_M = 200.0                 # a threat this close to containing the vehicle is not mirrored
MIRRORED_SOURCES = ("lav", "adsb")      # threats of these sources, and the operators' ("lav") zones
RADIUS_TOLERANCE_M = 0.5         # fence radii travel as float32


@dataclass(frozen=True)
class Circle:
    """An exclusion circle as it travels: degE7 and metres."""

    lat_e7: int
    lon_e7: int
    radius_m: float

    def matches(self, lat_e7: int, lon_e7: int, radius_m: float) -> bool:
        return (lat_e7, lon_e7) == (self.lat_e7, self.lon_e7) and abs(radius_m - self.radius_m) <= RADIUS_TOLERANCE_M


    @property
    def items(self) -> int:
        return 1


@dataclass(frozen=True)
class Polygon:
    """A polygon as it travels: its vertex items' command and vertices (degE7)."""

    command: int
    vertices: tuple[tuple[int, int], ...]

    @property
    def items(self) -> int:
        return len(self.vertices)


Shape = Circle | Polygon


@dataclass(frozen=True)
class MirrorFence:
    """The fence to upload: the operator's items, then the mirrored circles and zones."""

    items: tuple[MissionItem, ...]
    circles: tuple[Shape, ...]    # every mirrored shape (the name is the first version's: circles only)
    skipped: tuple[str, ...]      # threat and zone keys not mirrored (they would put the vehicle in breach)


def _contains_vehicle(track: ThreatTrack, world: World) -> bool:
    v = world.vehicle
    if v is None:
        return False
    dn = (v.lat_deg - track.lat_deg) * 111_320.0
    de = (v.lon_deg - track.lon_deg) * 111_320.0 * math.cos(math.radians(track.lat_deg))
    return math.hypot(dn, de) <= track.radius_m + MARGIN_M


def mirror_fence(operator_items: Sequence[MissionItem], world: World, max_items: int) -> MirrorFence:
    """The operator's fence followed by one exclusion circle per mirrored threat of ``world``, at most
    ``max_items`` items in all (the operator's are never dropped)."""
    items = [_as_seq(it, i) for i, it in enumerate(operator_items)]
    circles: list[Circle] = []
    skipped: list[str] = []
    for track in world.threats:
        if track.source not in MIRRORED_SOURCES:
            continue
        if _contains_vehicle(track, world):
            skipped.append(track.key)
            continue
        if len(items) >= max_items:
            skipped.append(track.key)
            continue
        c = Circle(deg_to_e7(track.lat_deg), deg_to_e7(track.lon_deg), float(track.radius_m))
        circles.append(c)
        items.append(MissionItem(len(items), MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, c.lat_e7, c.lon_e7, 0.0,
                                 param1=c.radius_m, frame=MAV_FRAME_GLOBAL_INT, mission_type=MissionType.FENCE))
    for zone in world.zones:
        if zone.source not in MIRRORED_SOURCES:
            continue
        shape, zone_items = _zone_items(zone, len(items))
        if _breaches(zone, world) or len(items) + len(zone_items) > max_items:
            skipped.append(zone.key)
            continue
        circles.append(shape)
        items.extend(zone_items)
    return MirrorFence(tuple(items), tuple(circles), tuple(skipped))


def _zone_items(zone: ZoneTrack, first_seq: int) -> tuple[Shape, list[MissionItem]]:
    """A zone as fence items (and the shape the mirror remembers it by)."""
    def item(seq: int, command: int, lat_e7: int, lon_e7: int, param1: float) -> MissionItem:
        return MissionItem(seq, command, lat_e7, lon_e7, 0.0, param1=param1, frame=MAV_FRAME_GLOBAL_INT,
                           mission_type=MissionType.FENCE)

    if zone.radius_m > 0 and zone.centre is not None:
        command = MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if zone.inclusion else MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        c = Circle(deg_to_e7(zone.centre[0]), deg_to_e7(zone.centre[1]), float(zone.radius_m))
        return c, [item(first_seq, command, c.lat_e7, c.lon_e7, c.radius_m)]
    command = MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if zone.inclusion else MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    vertices = tuple((deg_to_e7(lat), deg_to_e7(lon)) for lat, lon in zone.vertices)
    return Polygon(command, vertices), [item(first_seq + i, command, lat, lon, float(len(vertices)))
                                        for i, (lat, lon) in enumerate(vertices)]


def _breaches(zone: ZoneTrack, world: World) -> bool:
    """Whether the vehicle would be in breach of the zone were it on the fence (no-fly zones with
    ``MARGIN_M`` round them, operating areas ``MARGIN_M`` inside)."""
    v = world.vehicle
    if v is None:
        return False
    frame = LocalFrame(v.lat_deg, v.lon_deg)
    if zone.radius_m > 0 and zone.centre is not None:
        d = float(frame.distance_m(*zone.centre))
        return d >= zone.radius_m - MARGIN_M if zone.inclusion else d <= zone.radius_m + MARGIN_M
    e, n = frame.to_enu([p[0] for p in zone.vertices], [p[1] for p in zone.vertices])
    local = Zone(0, tuple(zip(np.asarray(e).tolist(), np.asarray(n).tolist())), inclusion=zone.inclusion,
                 margin=MARGIN_M)
    return local.contains((0.0, 0.0))


def _as_seq(item: MissionItem, seq: int) -> MissionItem:
    from dataclasses import replace

    return replace(item, seq=seq, mission_type=MissionType.FENCE, current=0)


CIRCLES = (MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION)
VERTICES = (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION)


def is_own(item: MissionItem, own: Iterable[Shape]) -> bool:
    return item.command in CIRCLES and any(
        isinstance(c, Circle) and c.matches(item.lat_e7, item.lon_e7, item.param1) for c in own)


def strip_own(items: Sequence[MissionItem], own: Iterable[Shape]) -> tuple[MissionItem, ...]:
    """A downloaded fence without the mirror's circles and polygons: the operator's fence."""
    own = tuple(own)
    polygons = {(p.command, p.vertices) for p in own if isinstance(p, Polygon)}
    kept: list[MissionItem] = []
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in VERTICES:
            run = [x for x in items[i:i + max(int(it.param1), 1)] if x.command == it.command]
            if (it.command, tuple((x.lat_e7, x.lon_e7) for x in run)) not in polygons:
                kept.extend(run)
            i += max(len(run), 1)
            continue
        if not is_own(it, own):
            kept.append(it)
        i += 1
    return tuple(_as_seq(it, i) for i, it in enumerate(kept))


def strip_own_tracks(fence: FenceSet, own: Iterable[Shape]) -> FenceSet:
    """The bridge's fence threats and zones (from :func:`lavlink.bridge.ingest.fence_update`) without
    the mirror's shapes, so that they are never planned with twice nor kept after their source went."""
    own = tuple(own)
    circles = [c for c in own if isinstance(c, Circle)]
    polygons = {p.vertices for p in own if isinstance(p, Polygon)}

    def own_zone(z: ZoneTrack) -> bool:
        if z.radius_m > 0 and z.centre is not None:
            return any(c.matches(deg_to_e7(z.centre[0]), deg_to_e7(z.centre[1]), z.radius_m) for c in circles)
        return tuple((deg_to_e7(a), deg_to_e7(b)) for a, b in z.vertices) in polygons

    return FenceSet(tuple(t for t in fence.tracks
                          if not any(c.matches(deg_to_e7(t.lat_deg), deg_to_e7(t.lon_deg), t.radius_m) for c in circles)),
                    tuple(z for z in fence.zones if not own_zone(z)), fence.owner)


def restore_items(operator_items: Sequence[MissionItem]) -> tuple[MissionItem, ...]:
    """What to upload at stop: the operator's fence alone (an empty upload clears the fence)."""
    return tuple(_as_seq(it, i) for i, it in enumerate(operator_items))


def same_circles(a: Sequence[Shape], b: Sequence[Shape]) -> bool:
    """The same mirrored shapes (circles to the radius tolerance), in order."""
    return len(a) == len(b) and all(
        x.matches(y.lat_e7, y.lon_e7, y.radius_m) if isinstance(x, Circle) and isinstance(y, Circle) else x == y
        for x, y in zip(a, b))
