"""The bridge's world model: what it knows of home, the vehicle, the threats, the zones and the target.

A :class:`World` is an immutable snapshot; :func:`apply` returns the world after one update. The
bridge thread owns the current world; readers never mutate it. Positions stay geodetic (they may
arrive before HOME_POSITION does) and become local east/north metres only when a plan is made.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from lavlink.foundations.geo import LocalFrame


@dataclass(frozen=True)
class ThreatTrack:
    """A threat disc: ``key`` is "lav:<sysid>:<threat_id>", "adsb:<icao>" or "fence:<vehicle>:<seq>"
    (an exclusion circle of vehicle ``<vehicle>``'s geofence)."""

    key: str
    source: str
    lat_deg: float
    lon_deg: float
    radius_m: float
    degree: float = 1.0
    vel_north_mps: float = 0.0
    vel_east_mps: float = 0.0
    stamp_s: float = 0.0          # when it was observed, on the bridge's clock

    @property
    def moving(self) -> bool:
        return self.vel_north_mps != 0.0 or self.vel_east_mps != 0.0


@dataclass(frozen=True)
class ZoneTrack:
    """A zone as drawn (:mod:`lavlink.bridge.zones`): a polygon of (lat, lon) vertices or, with
    ``radius_m > 0``, a circle round ``centre``; ``inclusion``: the operating area, else no-fly.
    ``key`` is "fence:<seq of its first item>" or "lav:<sysid>:<zone_id>"; shared by every
    vehicle, like the threats."""

    key: str
    source: str
    inclusion: bool = False
    vertices: tuple[tuple[float, float], ...] = ()
    centre: tuple[float, float] | None = None
    radius_m: float = 0.0
    name: str = ""


@dataclass(frozen=True)
class VehicleState:
    lat_deg: float
    lon_deg: float
    rel_alt_m: float
    vel_north_mps: float
    vel_east_mps: float
    stamp_s: float


@dataclass(frozen=True)
class Target:
    lat_deg: float
    lon_deg: float
    alt_m: float
    loiter_radius_m: float


@dataclass(frozen=True)
class World:
    home: LocalFrame | None = None
    vehicle: VehicleState | None = None
    threats: tuple[ThreatTrack, ...] = ()        # sorted by key: deterministic planning input
    target: Target | None = None
    mission_current: int | None = None           # MISSION_CURRENT: the item being flown ...
    mission_total: int | None = None             # ... and the item count as the autopilot reports it
    heartbeat_s: float | None = None
    vehicle_autopilot: int | None = None         # HEARTBEAT.autopilot (MAV_AUTOPILOT)
    vehicle_mode: int | None = None              # HEARTBEAT.custom_mode
    params: tuple[tuple[str, float], ...] = ()    # the vehicle's parameters the bridge read (sorted by name)
    version: int = 0                              # bumps on every change the planner could care about
    zones: tuple[ZoneTrack, ...] = ()            # sorted by key, like the threats
    fence_id: int | None = None                   # MISSION_CURRENT.fence_id (0: not announced)

    def threat(self, key: str) -> ThreatTrack | None:
        return next((t for t in self.threats if t.key == key), None)

    def param(self, name: str) -> float | None:
        """A parameter of the vehicle's, as read (PARAM_VALUE), or None before it is known."""
        return next((v for k, v in self.params if k == name), None)

    def zone(self, key: str) -> ZoneTrack | None:
        return next((z for z in self.zones if z.key == key), None)


# --- updates ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class HomeSet:
    home: LocalFrame


@dataclass(frozen=True)
class VehicleFix:
    vehicle: VehicleState


@dataclass(frozen=True)
class HeartbeatSeen:
    stamp_s: float
    autopilot: int | None = None
    custom_mode: int | None = None


@dataclass(frozen=True)
class MissionCurrentSet:
    seq: int
    total: int | None = None
    fence_id: int | None = None                   # the autopilot's fence plan id (PX4 sends it)


@dataclass(frozen=True)
class ParamSeen:
    """A PARAM_VALUE of the vehicle's (an INT32 already decoded)."""

    name: str
    value: float


@dataclass(frozen=True)
class ThreatUpsert:
    track: ThreatTrack


@dataclass(frozen=True)
class ThreatRemove:
    key: str


@dataclass(frozen=True)
class ThreatsClear:
    source: str                   # every threat of this source ("lav", "adsb", "fence") ...
    key_prefix: str = ""          # ... whose key starts with this (one sender's: "lav:<sysid>:")


@dataclass(frozen=True)
class FenceSet:
    """One vehicle's geofence: its exclusion circles as threats, its polygons and inclusion circle as
    zones (keys "fence:<owner>:<seq>"). They replace that vehicle's earlier ones; the fences of other
    vehicles stay."""

    tracks: tuple[ThreatTrack, ...]
    zones: tuple[ZoneTrack, ...] = ()             # the fence's polygons and inclusion circle
    owner: int = 0                                # the vehicle whose fence it is (keys fence:<owner>:)


@dataclass(frozen=True)
class ZoneUpsert:
    zone: ZoneTrack


@dataclass(frozen=True)
class ZoneRemove:
    key: str


@dataclass(frozen=True)
class ZonePartHeld:
    """A LAV_ZONE part taken in: its zone is not complete yet (the world does not change)."""

    key: str
    have: int
    count: int


@dataclass(frozen=True)
class ZonesClear:
    source: str                   # every zone of this source ...
    key_prefix: str = ""          # ... whose key starts with this (one sender's: "lav:<sysid>:")


@dataclass(frozen=True)
class TargetSet:
    target: Target
    system: int = 0               # the vehicle it is for (0: every vehicle)


Update = (HomeSet | VehicleFix | HeartbeatSeen | MissionCurrentSet | ThreatUpsert | ThreatRemove
          | ThreatsClear | FenceSet | TargetSet | ParamSeen | ZoneUpsert | ZoneRemove | ZonesClear | ZonePartHeld)


def _with_threats(world: World, threats: list[ThreatTrack]) -> World:
    ordered = tuple(sorted(threats, key=lambda t: t.key))
    if ordered == world.threats:
        return world
    return replace(world, threats=ordered, version=world.version + 1)


def _with_zones(world: World, zones: list[ZoneTrack]) -> World:
    ordered = tuple(sorted(zones, key=lambda z: z.key))
    if ordered == world.zones:
        return world
    return replace(world, zones=ordered, version=world.version + 1)


def apply(world: World, update: Update) -> World:
    """The world after ``update``; ``version`` bumps when home, threats, zones or target changed."""
    match update:
        case VehicleFix(vehicle):
            return replace(world, vehicle=vehicle)
        case HeartbeatSeen(stamp, autopilot, mode):
            return replace(world, heartbeat_s=stamp, vehicle_autopilot=autopilot, vehicle_mode=mode)
        case MissionCurrentSet(seq, total, fence_id):
            return replace(world, mission_current=seq, mission_total=total,
                           fence_id=world.fence_id if fence_id is None else fence_id)
        case ParamSeen(name, value):
            params = tuple(sorted({**dict(world.params), name: value}.items()))
            return world if params == world.params else replace(world, params=params)
        case HomeSet(home):
            return world if home == world.home else replace(world, home=home, version=world.version + 1)
        case TargetSet(target, _):
            return world if target == world.target else replace(world, target=target,
                                                                 version=world.version + 1)
        case ThreatUpsert(track):
            return _with_threats(world, [t for t in world.threats if t.key != track.key] + [track])
        case ThreatRemove(key):
            return _with_threats(world, [t for t in world.threats if t.key != key])
        case ThreatsClear(source, prefix):
            return _with_threats(world, [t for t in world.threats
                                         if t.source != source or not t.key.startswith(prefix)])
        case FenceSet(tracks, zones, owner):
            prefix = f"fence:{owner}:"
            world = _with_threats(world, [t for t in world.threats if t.source != "fence" or not t.key.startswith(prefix)]
                                  + list(tracks))
            return _with_zones(world, [z for z in world.zones if z.source != "fence" or not z.key.startswith(prefix)]
                               + list(zones))
        case ZoneUpsert(zone):
            return _with_zones(world, [z for z in world.zones if z.key != zone.key] + [zone])
        case ZoneRemove(key):
            return _with_zones(world, [z for z in world.zones if z.key != key])
        case ZonesClear(source, prefix):
            return _with_zones(world, [z for z in world.zones if z.source != source or not z.key.startswith(prefix)])
        case ZonePartHeld():
            return world
    raise TypeError(f"not a world update: {update!r}")


def expire(world: World, now_s: float, stale_s: float, source: str = "adsb") -> World:
    """Drop the tracks of ``source`` not heard from for ``stale_s`` seconds."""
    kept = [t for t in world.threats if t.source != source or now_s - t.stamp_s <= stale_s]
    return world if len(kept) == len(world.threats) else _with_threats(world, kept)
