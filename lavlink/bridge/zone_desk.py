"""The desk's answers about zones (sans-IO): what to say to LAV_ZONE and LAV_ZONE_LIST_REQUEST.

:class:`lavlink.bridge.desk.Desk` answers every LAV_ZONE part with a LAV_ACK (command 43020,
threat_id = zone_id) whose text comes from :func:`command_text`; a part that completes a zone, a
REMOVE and a CLEAR_ALL that changed the world are then reported like a LAV_THREAT (one LAV_CYCLE);
a part that only waits for the others is acknowledged alone. LAV_ZONE_LIST_REQUEST is answered with
:func:`zone_items`: every zone in parts of up to 16 vertices, one ``count = 0`` item for none.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lavlink.bridge.world import World, ZonePartHeld, ZoneTrack
from lavlink.bridge.zones import PART_POINTS, describe, kind_of, zone_parts
from lavlink.mavlink.dialects.lavlink_v20 import (
    LAV_ZONE_ACTION_CLEAR_ALL,
    LAV_ZONE_ACTION_REMOVE,
    LAV_ZONE_SOURCE_FENCE,
    LAV_ZONE_SOURCE_LAV,
)


@dataclass(frozen=True)
class ZoneItem:
    """LAV_ZONE_ITEM: one part of one zone (``count = 0``: no zones)."""

    target: tuple[int, int]
    request_id: int
    index: int
    count: int
    zone_id: int = 0
    source: int = LAV_ZONE_SOURCE_LAV
    source_system: int = 0
    kind: int = 0
    vertices: int = 0
    first: int = 0
    points: int = 0
    lat_e7: tuple[int, ...] = (0,) * PART_POINTS
    lon_e7: tuple[int, ...] = (0,) * PART_POINTS
    radius_m: float = 0.0

    def to_mavlink(self, mav: Any) -> Any:
        ts, tc = self.target
        return mav.MAVLink_lav_zone_item_message(ts, tc, self.request_id & 0xFFFF, self.index, self.count,
                                                 self.zone_id, self.source, self.source_system, self.kind,
                                                 self.vertices, self.first, self.points, list(self.lat_e7),
                                                 list(self.lon_e7), float(self.radius_m))


def zone_identity(key: str) -> tuple[int, int, int]:
    """(LAV_ZONE_SOURCE, source system, zone id) of a zone key."""
    parts = key.split(":")
    try:
        if parts[0] == "lav" and len(parts) == 3:
            return LAV_ZONE_SOURCE_LAV, int(parts[1]), int(parts[2])
        if parts[0] == "fence" and len(parts) == 3:      # fence:<vehicle>:<seq>
            return LAV_ZONE_SOURCE_FENCE, int(parts[1]), int(parts[2])
    except ValueError:
        pass
    return LAV_ZONE_SOURCE_LAV, 0, 0


def zone_items(world: World, target: tuple[int, int], request_id: int) -> list[ZoneItem]:
    """The zone picture, part by part, ordered by source and id."""
    zones = sorted(world.zones, key=lambda z: zone_identity(z.key))
    rows: list[tuple[ZoneTrack, tuple[int, int, list[int], list[int]]]] = []
    for z in zones:
        points = [z.centre] if z.radius_m > 0 and z.centre is not None else list(z.vertices)
        rows += [(z, part) for part in zone_parts(0, kind_of(z), points, z.radius_m)]
    if not rows:
        return [ZoneItem(target, request_id, 0, 0)]
    out = []
    for i, (z, (first, points, lat, lon)) in enumerate(rows):
        source, system, zid = zone_identity(z.key)
        out.append(ZoneItem(target, request_id, i, len(rows), zid, source, system, kind_of(z),
                            1 if z.radius_m > 0 else len(z.vertices), first, points, tuple(lat), tuple(lon),
                            z.radius_m))
    return out


def command_text(msg: Any, outcome: Any, before: World, after: World) -> str:
    """What one accepted LAV_ZONE did, for people (LAV_ACK.text, 50 characters)."""
    key = f"lav:{msg.get_srcSystem()}:{msg.zone_id}"
    if isinstance(outcome, ZonePartHeld):
        return f"zone {key}: {outcome.have}/{outcome.count} vertices held"
    if msg.action == LAV_ZONE_ACTION_CLEAR_ALL:
        return f"cleared {len(before.zones) - len(after.zones)} zones of system {msg.get_srcSystem()}"
    if msg.action == LAV_ZONE_ACTION_REMOVE:
        return f"zone {key} removed" if before.zone(key) is not None else f"no zone {key}: nothing removed"
    zone = after.zone(key)
    verb = "added" if before.zone(key) is None else ("updated" if after.version != before.version else "unchanged")
    return f"{describe(zone)} {verb}" if zone is not None else f"zone {key} {verb}"
