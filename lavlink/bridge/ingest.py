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
from collections.abc import Sequence
from typing import Any

from lavlink.bridge.config import BridgeConfig
from lavlink.bridge.px4_rules import WATCHED_PARAMS
from lavlink.bridge.world import (
    FenceSet,
    HeartbeatSeen,
    HomeSet,
    MissionCurrentSet,
    ParamSeen,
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
from lavlink.mavlink.autopilot import PX4, detect
from lavlink.mavlink.dialects.lavlink_v20 import (
    ADSB_FLAGS_VALID_COORDS,
    ADSB_FLAGS_VALID_HEADING,
    ADSB_FLAGS_VALID_VELOCITY,
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
)
from lavlink.mavlink.lav_codes import ADD_OR_UPDATE, CLEAR_ALL, MOVE, REMOVE   # LAV_THREAT_ACTION
from lavlink.mavlink.px4_wire import param_int
from lavlink.foundations.ratelog import CountingLog

log = logging.getLogger(__name__)

MAX_TTL_S = 7 * 24 * 3600.0     # LAV_THREAT.ttl (an extension field) at most a week
MAX_ALTITUDE_M = 20_000.0
MAX_HEADING_CDEG = 35_999
HOME_JITTER_M = 2.0             # a HOME_POSITION closer than this to the known home is the same home
#: messages that change threats, zones or the target: these need an allow-listed source
SOURCED = ("LAV_THREAT", "LAV_TARGET", "ADSB_VEHICLE", "LAV_ZONE")


@dataclass(frozen=True)
class Rejected:
    """Why a message was dropped: ``reason`` is what it is counted under (a few fixed texts),
    ``detail`` what the sender needs to mend it (the value and the limit)."""

    reason: str
    msg_type: str
    detail: str = ""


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
        self._homes: Sequence[LocalFrame] | None = None
        z = config.zones
        self._zones = ZoneAssembler(config.limits.area_km, z.max_count, z.max_vertices)

    def ingest(self, msg: Any, world: World, now_s: float, homes: Sequence[LocalFrame] | None = None) -> Outcome:
        """What ``msg`` does to ``world``. ``homes``: the homes of every vehicle a threat or target
        may be for (a fleet's); by default ``world.home``."""
        self._homes = homes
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

    def _beyond_area(self, world: World, pos: tuple[float, float], kind: str) -> Rejected | None:
        """Farther from every home than ``limits.area_km`` (unknown until a home is known: then the
        problem builder leaves such threats out): the rejection says how far, and whether latitude
        and longitude were swapped (the position then lies within the area)."""
        homes = self._homes if self._homes is not None else [h for h in (world.home,) if h is not None]
        limit_m = self.config.limits.area_km * 1000.0
        if not homes:
            return None
        distance_m = min(float(home.distance_m(*pos)) for home in homes)
        if distance_m <= limit_m:
            return None
        where = "home" if len(homes) == 1 else "every vehicle's home"
        detail = f"{distance_m / 1000.0:.0f} km from {where}, beyond limits.area_km = {limit_m / 1000.0:g} km"
        lat, lon = pos
        if -90.0 <= lon <= 90.0 and min(float(home.distance_m(lon, lat)) for home in homes) <= limit_m:
            detail += "; latitude and longitude swapped?"     # swapped, it lies within the area
        return Rejected("beyond the planning area", kind, detail)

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
        home = world.home
        if (home is not None and float(home.distance_m(*pos)) < HOME_JITTER_M
                and abs(alt - home.alt_m) < HOME_JITTER_M):
            # PX4 streams HOME_POSITION (0.5 Hz on its API link) and its SIH computes it in
            # float32: it wanders by half a metre, which is noise, not a move (each would replan)
            return None
        return HomeSet(LocalFrame(pos[0], pos[1], alt))

    def _on_mission_current(self, msg: Any, world: World, now_s: float) -> Outcome:
        if not self._from_vehicle(msg):
            return None
        return MissionCurrentSet(int(msg.seq), int(msg.total), fence_id_of(msg))

    def _on_lav_zone(self, msg: Any, world: World, now_s: float) -> Outcome:
        """An operator's zone part (lavlink.bridge.zones.ZoneAssembler): a reason when refused."""
        outcome = self._zones.ingest(msg, world, now_s)
        return Rejected(outcome, "LAV_ZONE") if isinstance(outcome, str) else outcome

    def _on_param_value(self, msg: Any, world: World, now_s: float) -> Outcome:
        """A parameter of the vehicle's: PX4 sends an INT32 bytewise in the float
        (``MavlinkParametersManager::send_param``), other autopilots its value cast."""
        if not self._from_vehicle(msg):
            return None
        name = str(msg.param_id).rstrip("\0")
        if name not in WATCHED_PARAMS:
            return None       # PX4 also sends a PARAM_VALUE for every parameter that changes
        px4 = world.vehicle_autopilot == PX4.mav_autopilot
        value = param_int(msg) if px4 else None
        value = float(msg.param_value) if value is None else float(value)
        if not name or not _finite(value):
            return Rejected("parameter value not finite", "PARAM_VALUE")
        return ParamSeen(name, value)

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
        if (far := self._beyond_area(world, pos, "LAV_THREAT")) is not None:
            return far
        ttl = getattr(msg, "ttl", 0.0)      # the extension field: 0 from senders without it
        if not _finite(ttl) or not 0.0 <= ttl <= MAX_TTL_S:
            return Rejected("ttl out of range", "LAV_THREAT", f"{ttl:g} s; the bridge takes 0 (never) to {MAX_TTL_S:g} s")
        if not _finite(msg.radius, msg.degree, msg.vel_north, msg.vel_east):
            return Rejected("non-finite field", "LAV_THREAT")
        if not 0.0 < msg.radius <= limits.max_radius_m:
            return Rejected("radius out of range", "LAV_THREAT",
                            f"{msg.radius:g} m; the bridge takes > 0 up to threats.max_radius_m = "
                            f"{limits.max_radius_m:g} m")
        if not 0.0 < msg.degree <= limits.max_degree:
            return Rejected("degree out of range", "LAV_THREAT",
                            f"{msg.degree:g}; the bridge takes > 0 up to threats.max_degree = {limits.max_degree:g}")
        if (speed := math.hypot(msg.vel_north, msg.vel_east)) > limits.max_speed_mps:
            return Rejected("speed out of range", "LAV_THREAT",
                            f"{speed:g} m/s; the bridge takes up to threats.max_speed_mps = {limits.max_speed_mps:g} m/s")
        if world.threat(key) is None and len(world.threats) >= limits.max_count:
            return Rejected("too many threats", "LAV_THREAT",
                            f"the bridge holds threats.max_count = {limits.max_count} threats")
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
        if (far := self._beyond_area(world, pos, "LAV_TARGET")) is not None:
            return far
        if not _finite(msg.alt, msg.loiter_radius):
            return Rejected("non-finite field", "LAV_TARGET")
        if not 0.0 < msg.alt <= MAX_ALTITUDE_M:
            return Rejected("altitude out of range", "LAV_TARGET",
                            f"{msg.alt:g} m; the bridge takes > 0 up to {MAX_ALTITUDE_M:g} m above home")
        if not 0.0 <= msg.loiter_radius <= self.config.threats.max_radius_m:
            return Rejected("loiter radius out of range", "LAV_TARGET",
                            f"{msg.loiter_radius:g} m; the bridge takes 0 (its own) up to threats.max_radius_m = "
                            f"{self.config.threats.max_radius_m:g} m")
        radius = float(msg.loiter_radius) or self.config.mission.loiter_radius_m
        # the extension field: 0 (every vehicle) from senders without it
        return TargetSet(Target(pos[0], pos[1], float(msg.alt), radius), int(getattr(msg, "vehicle", 0)))

    def _on_adsb_vehicle(self, msg: Any, world: World, now_s: float) -> Outcome:
        cfg = self.config.adsb
        if not cfg.enabled:
            return None
        if not msg.flags & ADSB_FLAGS_VALID_COORDS:
            return Rejected("adsb coordinates not valid", "ADSB_VEHICLE")
        pos = _latlon(msg.lat, msg.lon)
        if isinstance(pos, str):
            return Rejected(pos, "ADSB_VEHICLE")
        if (far := self._beyond_area(world, pos, "ADSB_VEHICLE")) is not None:
            return far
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


def fence_update(items: Any, world: World, config: BridgeConfig, owner: int = 0) -> FenceSet:
    """Vehicle ``owner``'s downloaded geofence: its exclusion circles as threats (:func:`fence_threats`)
    and its polygons and inclusion circle as zones (:func:`lavlink.bridge.zones.fence_zones`), keyed
    ``fence:<owner>:<seq>`` so that one vehicle's fence never replaces another's."""
    circles = fence_threats(items, config.threats.max_radius_m, config.threats.max_count, owner)
    z = config.zones
    zones, _ = fence_zones(items, world, config.limits.area_km, z.max_count, z.max_vertices, owner)
    return FenceSet(circles.tracks, zones, owner)


def fence_threats(items: Any, max_radius_m: float, max_count: int | None = None, owner: int = 0) -> FenceSet:
    """The exclusion circles of vehicle ``owner``'s downloaded geofence as threats (other fence
    items are kept out), at most ``max_count`` of them (the rest is logged and ignored).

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
        tracks.append(ThreatTrack(key=f"fence:{owner}:{item.seq}", source="fence", lat_deg=pos[0], lon_deg=pos[1],
                                  radius_m=float(item.param1)))
    return FenceSet(tuple(tracks), owner=owner)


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
