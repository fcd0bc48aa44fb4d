"""The threat picture mirrored into the vehicle's geofence (``fence.mirror``; off by default).

GCSs draw the vehicle's geofence: QGroundControl and Mission Planner show exclusion circles on their
maps, but know nothing of LAV_THREAT. With ``fence.mirror = true`` the bridge uploads a fence made
of **the operator's own fence items, unchanged and first**, followed by one
``MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION`` per threat it plans around (LAV_THREAT and ADS-B; the
fence's own circles are already there). This changes what the autopilot enforces (README: breach
actions on ArduPilot and PX4), so:

- a threat whose circle holds the vehicle (with ``MARGIN_M``) is **not** mirrored: uploading it would
  put the vehicle in breach at once;
- the circles are the threats' radii, not the planner's larger ones (the margin is the planner's);
- the bridge never reads its own circles back as threats: :func:`strip_own` removes from a
  downloaded fence every exclusion circle equal (position in degE7, radius to 0.5 m) to one the
  mirror uploaded;
- on stop the operator's fence is uploaded again, alone (:func:`restore_items`).

Sans-IO: the functions here build item lists and compare them; :class:`lavlink.bridge.desk_runtime.FenceMirrorRuntime`
downloads, uploads and restores.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from lavlink.bridge.world import FenceSet, ThreatTrack, World
from lavlink.mavlink.dialects.lavlink_v20 import MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, MAV_FRAME_GLOBAL_INT
from lavlink.mavlink.items import MissionItem, MissionType, deg_to_e7

MARGIN_M = 200.0                 # a threat this close to containing the vehicle is not mirrored
MIRRORED_SOURCES = ("lav", "adsb")
RADIUS_TOLERANCE_M = 0.5         # fence radii travel as float32


@dataclass(frozen=True)
class Circle:
    """An exclusion circle as it travels: degE7 and metres."""

    lat_e7: int
    lon_e7: int
    radius_m: float

    def matches(self, lat_e7: int, lon_e7: int, radius_m: float) -> bool:
        return (lat_e7, lon_e7) == (self.lat_e7, self.lon_e7) and abs(radius_m - self.radius_m) <= RADIUS_TOLERANCE_M


@dataclass(frozen=True)
class MirrorFence:
    """The fence to upload: the operator's items, then the mirrored circles."""

    items: tuple[MissionItem, ...]
    circles: tuple[Circle, ...]
    skipped: tuple[str, ...]      # threat keys not mirrored (they hold the vehicle)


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
    return MirrorFence(tuple(items), tuple(circles), tuple(skipped))


def _as_seq(item: MissionItem, seq: int) -> MissionItem:
    from dataclasses import replace

    return replace(item, seq=seq, mission_type=MissionType.FENCE, current=0)


def is_own(item: MissionItem, own: Iterable[Circle]) -> bool:
    return item.command == MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION and any(
        c.matches(item.lat_e7, item.lon_e7, item.param1) for c in own)


def strip_own(items: Sequence[MissionItem], own: Iterable[Circle]) -> tuple[MissionItem, ...]:
    """A downloaded fence without the mirror's circles: the operator's fence."""
    own = tuple(own)
    return tuple(_as_seq(it, i) for i, it in enumerate(it for it in items if not is_own(it, own)))


def strip_own_tracks(fence: FenceSet, own: Iterable[Circle]) -> FenceSet:
    """The bridge's fence threats (from :func:`lavlink.bridge.ingest.fence_threats`) without the
    mirror's circles, so that they are never planned around twice nor kept after their threat went."""
    own = tuple(own)
    return FenceSet(tuple(t for t in fence.tracks
                          if not any(c.matches(deg_to_e7(t.lat_deg), deg_to_e7(t.lon_deg), t.radius_m) for c in own)),
                    fence.owner)


def restore_items(operator_items: Sequence[MissionItem]) -> tuple[MissionItem, ...]:
    """What to upload at stop: the operator's fence alone (an empty upload clears the fence)."""
    return tuple(_as_seq(it, i) for i, it in enumerate(operator_items))


def same_circles(a: Sequence[Circle], b: Sequence[Circle]) -> bool:
    return len(a) == len(b) and all(x.matches(y.lat_e7, y.lon_e7, y.radius_m) for x, y in zip(a, b))
