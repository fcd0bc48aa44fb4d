"""Ingestion: MAVLink messages in, validated world updates out — or a rejection with its reason.

:class:`Ingestor` is sans-IO: it maps (message, world, time) to one world update or a rejection,
and keeps only its counters; it opens no socket, starts no thread and reads no clock (the time is
passed in). Every field the bridge acts on is checked (finite, in range, known enum value); a bad message changes nothing, and the
:class:`Ingestor` counts it by reason so that operators and tests can see what was dropped. Threat
and target updates are accepted only from the allow-listed source systems (``security.sources``).

Rejections are counted and logged by :class:`lavlink.foundations.ratelog.CountingLog` (the first of each reason
at once, then a summary at most every few seconds): a flood of bad input stays a few log lines.

:class:`SourceRateLimiter` (a token bucket per source system) is applied by the bridge on the
listen link's reader thread, before messages are queued, so a flood never fills the inbox.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, replace
from typing import Any

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.world import (
    FenceSet,
    HeartbeatSeen,
    HomeSet,
    MissionCurrentSet,
    Target,
    TargetSet,
    ThreatRemove,
    ThreatsClear,
    ThreatTrack,
    ThreatUpsert,
    Update,
    VehicleFix,
    VehicleState,
    World,
)
from lavlink.bridge.zones import ZoneAssembler, fence_id_of, fence_zones
from lavlink.foundations.geo import LocalFrame
from lavlink.mavlink.autopilot import detect
from lavlink.mavlink.dialects.lavlink_v20 import (
    ADSB_FLAGS_VALID_COORDS,
    ADSB_FLAGS_VALID_HEADING,
    ADSB_FLAGS_VALID_VELOCITY,
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
)
from lavlink.mavlink.lav_codes import ADD_OR_UPDATE, CLEAR_ALL, MOVE, REMOVE   # LAV_THREAT_ACTION
from lavlink.foundations.ratelog import CountingLog

log = logging.getLogger(__name__)

MAX_TTL_S = 7 * 24 * 3600.0     # LAV_THREAT.ttl (an extension field) at most a week
MAX_ALTITUDE_M = 20_000.0
MAX_HEADING_CDEG = 35_999
#: messages that change threats, zones or the target: these need an allow-listed source
SOURCED = ("LAV_THREAT", "LAV_TARGET", "ADSB_VEHICLE", "LAV_ZONE")


@dataclass(frozen=True)
class Rejected:
    """Why a message was dropped."""

    reason: str
    msg_type: str


Outcome = Update | Rejected | None      # None: a message the bridge has no use for


def _latlon(lat_e7: Any, lon_e7: Any) -> tuple[float, float] | str:
    if not isinstance(lat_e7, int) or not isinstance(lon_e7, int):
        return "position not integer degE7"
    lat, lon = lat_e7 / 1e7, lon_e7 / 1e7
    if not -90.0 <= lat <= 90.0:
        return "latitude out of range"
    if not -180.0 <= lon <= 180.0:
        return "longitude out of range"
    return lat, lon


def _finite(*values: Any) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


class Ingestor:
    """Turns messages into updates for one bridge; counts what it accepts and rejects."""

    def __init__(self, config: BridgeConfig) -> None:
        self.config = config
        self.accepted: Counter[str] = Counter()
        self._rejections = CountingLog(log)
        self._sources = frozenset(config.security.sources)
        z = config.zones
        self._zones = ZoneAssembler(config.limits.area_km, z.max_count, z.max_vertices)

    def ingest(self, msg: Any, world: World, now_s: float) -> Outcome:
        kind = msg.get_type()
        handler = getattr(self, f"_on_{kind.lower()}", None)
        if handler is None:
            return None
        if self._sources and kind in SOURCED and msg.get_srcSystem() not in self._sources:
            outcome: Outcome = Rejected("source not allowed", kind)
        else:
            outcome = handler(msg, world, now_s)
        if isinstance(outcome, Rejected):
            self._rejections.count(outcome.reason, now_s, f"dropped {outcome.msg_type} from {msg.get_srcSystem()}/"
                                   f"{msg.get_srcComponent()}: {outcome.reason}")
        elif outcome is not None:
            self.accepted[kind] += 1
        return outcome

    @property
    def rejected(self) -> Counter[str]:
        """Messages rejected so far, by reason."""
        return self._rejections.counts()

    def _beyond_area(self, world: World, pos: tuple[float, float]) -> bool:
        """Farther from home than ``limits.area_km`` (unknown until home is known: then the problem
        builder leaves such threats out)."""
        home = world.home
        return home is not None and float(home.distance_m(*pos)) > self.config.limits.area_km * 1000.0

    def _from_vehicle(self, msg: Any) -> bool:
        ids = self.config.ids
        return msg.get_srcSystem() == ids.vehicle_system and msg.get_srcComponent() == ids.vehicle_component

    # --- the vehicle ---------------------------------------------------------------------------------

    def _on_heartbeat(self, msg: Any, world: World, now_s: float) -> Outcome:
        if not self._from_vehicle(msg):
            return None
        autopilot = int(msg.autopilot)
        known = world.vehicle_autopilot
        if known is not None and detect(known) is not None and autopilot != known:
            # the vehicle's firmware does not change under a running bridge; a HEARTBEAT naming
            # another autopilot with the vehicle's ids is spoofed (it would change how missions are
            # built): refused, counted. A vehicle really re-flashed needs a bridge restart. Only an
            # autopilot lavlink knows is kept against the others: a first HEARTBEAT naming an unknown
            # one (a corrupted frame, a spoof) must not lock the vehicle's real one out for good.
            return Rejected("HEARTBEAT names another autopilot than the vehicle's", "HEARTBEAT")
        return HeartbeatSeen(now_s, autopilot=autopilot, custom_mode=int(msg.custom_mode))

    def _on_global_position_int(self, msg: Any, world: World, now_s: float) -> Outcome:
        if not self._from_vehicle(msg):
            return None
        pos = _latlon(msg.lat, msg.lon)
        if isinstance(pos, str):
            return Rejected(pos, "GLOBAL_POSITION_INT")
        if not _finite(msg.relative_alt, msg.vx, msg.vy):
            return Rejected("non-finite field", "GLOBAL_POSITION_INT")
        return VehicleFix(VehicleState(lat_deg=pos[0], lon_deg=pos[1], rel_alt_m=msg.relative_alt / 1000.0,
                                       vel_north_mps=msg.vx / 100.0, vel_east_mps=msg.vy / 100.0,
                                       stamp_s=now_s))

    def _on_home_position(self, msg: Any, world: World, now_s: float) -> Outcome:
        if not self._from_vehicle(msg):
            return None
        pos = _latlon(msg.latitude, msg.longitude)
        if isinstance(pos, str):
            return Rejected(pos, "HOME_POSITION")
        alt = msg.altitude / 1000.0
        if not _finite(alt) or abs(alt) > MAX_ALTITUDE_M:
            return Rejected("altitude out of range", "HOME_POSITION")
        return HomeSet(LocalFrame(pos[0], pos[1], alt))

    def _on_mission_current(self, msg: Any, world: World, now_s: float) -> Outcome:
        if not self._from_vehicle(msg):
            return None
        return MissionCurrentSet(int(msg.seq), int(msg.total), fence_id_of(msg))

    def _on_lav_zone(self, msg: Any, world: World, now_s: float) -> Outcome:
        """An operator's zone part (lavlink.bridge.zones.ZoneAssembler): a reason when refused."""
        outcome = self._zones.ingest(msg, world, now_s)
        return Rejected(outcome, "LAV_ZONE") if isinstance(outcome, str) else outcome

    # --- threats and the target ----------------------------------------------------------------------

    def _on_lav_threat(self, msg: Any, world: World, now_s: float) -> Outcome:
        limits = self.config.threats
        key = f"lav:{msg.get_srcSystem()}:{msg.threat_id}"
        if msg.action == CLEAR_ALL:
            # one threat source clearing its picture must not wipe another source's threats
            return ThreatsClear("lav", f"lav:{msg.get_srcSystem()}:")
        if msg.action == REMOVE:
            return ThreatRemove(key)
        if msg.action == MOVE:      # lavlink threat move
            return self._move_lav_threat(msg, world.threat(key), now_s)
        if msg.action != ADD_OR_UPDATE:
            return Rejected("unknown action", "LAV_THREAT")
        pos = _latlon(msg.lat, msg.lon)
        if isinstance(pos, str):
            return Rejected(pos, "LAV_THREAT")
        if self._beyond_area(world, pos):
            return Rejected("beyond the planning area", "LAV_THREAT")
        ttl = getattr(msg, "ttl", 0.0)      # the extension field: 0 from senders without it
        if not _finite(ttl) or not 0.0 <= ttl <= MAX_TTL_S:
            return Rejected("ttl out of range", "LAV_THREAT")
        if not _finite(msg.radius, msg.degree, msg.vel_north, msg.vel_east):
            return Rejected("non-finite field", "LAV_THREAT")
        if not 0.0 < msg.radius <= limits.max_radius_m:
            return Rejected("radius out of range", "LAV_THREAT")
        if not 0.0 < msg.degree <= limits.max_degree:
            return Rejected("degree out of range", "LAV_THREAT")
        if math.hypot(msg.vel_north, msg.vel_east) > limits.max_speed_mps:
            return Rejected("speed out of range", "LAV_THREAT")
        if world.threat(key) is None and len(world.threats) >= limits.max_count:
            return Rejected("too many threats", "LAV_THREAT")
        return ThreatUpsert(ThreatTrack(key=key, source="lav", lat_deg=pos[0], lon_deg=pos[1],
                                        radius_m=float(msg.radius), degree=float(msg.degree),
                                        vel_north_mps=float(msg.vel_north), vel_east_mps=float(msg.vel_east),
                                        stamp_s=now_s))

    def _move_lav_threat(self, msg: Any, track: ThreatTrack | None, now_s: float) -> Outcome:
        if track is None:
            return Rejected("unknown threat id", "LAV_THREAT")
        pos = _latlon(msg.lat, msg.lon)
        if isinstance(pos, str):
            return Rejected(pos, "LAV_THREAT")
        return ThreatUpsert(replace(track, lat_deg=pos[0], lon_deg=pos[1], stamp_s=now_s))

    def _on_lav_target(self, msg: Any, world: World, now_s: float) -> Outcome:
        pos = _latlon(msg.lat, msg.lon)
        if isinstance(pos, str):
            return Rejected(pos, "LAV_TARGET")
        if self._beyond_area(world, pos):
            return Rejected("beyond the planning area", "LAV_TARGET")
        if not _finite(msg.alt, msg.loiter_radius):
            return Rejected("non-finite field", "LAV_TARGET")
        if not 0.0 < msg.alt <= MAX_ALTITUDE_M:
            return Rejected("altitude out of range", "LAV_TARGET")
        if not 0.0 <= msg.loiter_radius <= self.config.threats.max_radius_m:
            return Rejected("loiter radius out of range", "LAV_TARGET")
        radius = float(msg.loiter_radius) or self.config.mission.loiter_radius_m
        return TargetSet(Target(pos[0], pos[1], float(msg.alt), radius))

    def _on_adsb_vehicle(self, msg: Any, world: World, now_s: float) -> Outcome:
        cfg = self.config.adsb
        if not cfg.enabled:
            return None
        if not msg.flags & ADSB_FLAGS_VALID_COORDS:
            return Rejected("adsb coordinates not valid", "ADSB_VEHICLE")
        pos = _latlon(msg.lat, msg.lon)
        if isinstance(pos, str):
            return Rejected(pos, "ADSB_VEHICLE")
        if self._beyond_area(world, pos):
            return Rejected("beyond the planning area", "ADSB_VEHICLE")
        if msg.tslc > cfg.stale_s:
            return Rejected("adsb track stale", "ADSB_VEHICLE")
        if not isinstance(msg.ICAO_address, int) or not 0 <= msg.ICAO_address <= 0xFFFFFF:
            return Rejected("adsb ICAO address out of range", "ADSB_VEHICLE")
        key = f"adsb:{msg.ICAO_address:06X}"
        vn = ve = 0.0
        valid_motion = ADSB_FLAGS_VALID_HEADING | ADSB_FLAGS_VALID_VELOCITY
        if msg.flags & valid_motion == valid_motion:
            if not 0 <= msg.heading <= MAX_HEADING_CDEG:
                return Rejected("heading out of range", "ADSB_VEHICLE")
            speed, heading = msg.hor_velocity / 100.0, math.radians(msg.heading / 100.0)
            if speed > self.config.threats.max_speed_mps:
                return Rejected("speed out of range", "ADSB_VEHICLE")
            vn, ve = speed * math.cos(heading), speed * math.sin(heading)
        if world.threat(key) is None and len(world.threats) >= self.config.threats.max_count:
            return Rejected("too many threats", "ADSB_VEHICLE")
        return ThreatUpsert(ThreatTrack(key=key, source="adsb", lat_deg=pos[0], lon_deg=pos[1],
                                        radius_m=cfg.radius_m, degree=cfg.degree, vel_north_mps=vn,
                                        vel_east_mps=ve, stamp_s=now_s - float(msg.tslc)))


def fence_update(items: Any, world: World, config: BridgeConfig) -> FenceSet:
    """A downloaded geofence: its exclusion circles as threats (:func:`fence_threats`) and its
    polygons and inclusion circle as zones (:func:`lavlink.bridge.zones.fence_zones`)."""
    circles = fence_threats(items, config.threats.max_radius_m, config.threats.max_count)
    z = config.zones
    zones, _ = fence_zones(items, world, config.limits.area_km, z.max_count, z.max_vertices)
    return FenceSet(circles.tracks, zones)


def fence_threats(items: Any, max_radius_m: float, max_count: int | None = None) -> FenceSet:
    """The exclusion circles of a downloaded geofence as threats (other fence items are kept out),
    at most ``max_count`` of them (the rest is logged and ignored).

    Fences do not move, so their tracks carry no observation time: the same fence downloaded again
    is the same world, and only a changed fence wakes the triggers."""
    tracks: list[ThreatTrack] = []
    for item in items:
        if max_count is not None and len(tracks) >= max_count:
            log.warning("fence: more than %d exclusion circles; the rest is ignored", max_count)
            break
        if item.command != MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION:
            continue
        pos = _latlon(item.lat_e7, item.lon_e7)
        if isinstance(pos, str) or not _finite(item.param1) or not 0 < item.param1 <= max_radius_m:
            log.warning("fence item %d ignored: not a valid exclusion circle", item.seq)
            continue
        tracks.append(ThreatTrack(key=f"fence:{item.seq}", source="fence", lat_deg=pos[0], lon_deg=pos[1],
                                  radius_m=float(item.param1)))
    return FenceSet(tuple(tracks))


class SourceRateLimiter:
    """A token bucket per source system: ``rate_hz`` messages per second, bursts up to ``burst``.

    At most 256 buckets exist (system ids are one byte), so its memory is bounded whatever arrives.
    Single-threaded: the listen link's reader thread is its only caller.
    """

    def __init__(self, rate_hz: float, burst: int) -> None:
        if rate_hz <= 0 or burst < 1:
            raise ValueError("rate_hz must be > 0 and burst >= 1")
        self.rate_hz, self.burst = rate_hz, float(burst)
        self._buckets: dict[int, tuple[float, float]] = {}   # system -> (tokens, at)
        self.dropped: Counter[int] = Counter()

    @property
    def tracked(self) -> int:
        """Source systems with a bucket (at most 256: ids are bytes, so memory stays bounded)."""
        return len(self._buckets)

    def allow(self, system: int, now_s: float) -> bool:
        """Whether one more message from ``system`` fits now (a refused one is counted)."""
        system &= 0xFF
        tokens, at = self._buckets.get(system, (self.burst, now_s))
        tokens = min(self.burst, tokens + max(0.0, now_s - at) * self.rate_hz)
        if tokens >= 1.0:
            self._buckets[system] = (tokens - 1.0, now_s)
            return True
        self._buckets[system] = (tokens, now_s)
        self.dropped[system] += 1
        return False
