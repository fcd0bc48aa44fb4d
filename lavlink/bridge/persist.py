"""The threat picture on disk, so that what the bridge was told survives a crash or a restart.

What is kept: every threat a source reported (LAV_THREAT) or an ADS-B receiver tracked, with its
source, position, radius, degree, velocity and the wall-clock time it was observed, every zone an
operator sent (LAV_ZONE: its vertices or centre and radius, no-fly or operating area), and each
vehicle's target (LAV_TARGET), by system id. The vehicles' geofences — circles and polygons — are
not kept: they are read from the vehicles at every start. A file of format 1 (one vehicle) holds one
target: it is restored for every vehicle.

Expiry: a LAV_THREAT has no lifetime — it stays in force until its source removes or clears it, so it
is restored whatever its age. An ADS-B track expires ``adsb.stale_s`` after it was last heard, on
the wall clock, so a restart after that forgets it.

The file is JSON, bounded by ``threats.max_count``, written whole to a temporary file, flushed to
disk and renamed over the old one (atomic: a crash mid-write leaves the previous version). The world
thread writes it whenever the kept picture changes, at most every :data:`COALESCE_S`, and always
before it hands a planning job to the mission thread: no plan is ever uploaded that the file does
not cover.

**A restart and the target** (:func:`choose_target`): a ``--target`` typed for this run wins over
the target the last run saved, which wins over the config's ``[target]`` (a default, older than
anything an operator said since). The loser is not silently dropped: the bridge says at start which
target it flies to and why, and ``lavlink status`` shows a saved target that was not restored.
"""

from __future__ import annotations

import json
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Mapping
from typing import Any

from lavlink.bridge.world import Target, ThreatTrack, World, ZoneTrack
from lavlink.mavlink.lav_codes import ORIGIN_COMMAND_LINE, ORIGIN_CONFIG, ORIGIN_RESTORED, ORIGIN_UNKNOWN

log = logging.getLogger(__name__)

FORMAT = 2
READABLE = (1, 2)
COALESCE_S = 0.2
KEPT_SOURCES = ("lav", "adsb")
KEPT_ZONE_SOURCES = ("lav",)


Picture = tuple[tuple[ThreatTrack, ...], tuple[tuple[int, Target], ...], tuple[ZoneTrack, ...]]


def kept(picture: World, targets: Mapping[int, Target | None]) -> Picture:
    """The part of the fleet's world the file keeps: the kept threats, the targets by system id and
    the operators' zones."""
    return (tuple(t for t in picture.threats if t.source in KEPT_SOURCES),
            tuple(sorted((s, g) for s, g in targets.items() if g is not None)),
            tuple(z for z in picture.zones if z.source in KEPT_ZONE_SOURCES))


@dataclass(frozen=True)
class Restored:
    threats: tuple[ThreatTrack, ...]
    targets: dict[int, Target]     # by system id; 0: every vehicle (a file of format 1)
    forgotten: int                 # ADS-B tracks too old to restore
    zones: tuple[ZoneTrack, ...] = ()


class WorldFile:
    """One bridge's threat picture file. The clock pair converts the bridge's monotonic stamps to
    wall-clock times and back, since a monotonic clock does not survive a restart."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def save(self, picture: World, targets: Mapping[int, Target | None], now_s: float, wall_s: float) -> None:
        threats, by_system, zones = kept(picture, targets)
        data = {
            "format": FORMAT, "saved_wall_s": wall_s,
            "threats": [{"key": t.key, "source": t.source, "lat_deg": t.lat_deg, "lon_deg": t.lon_deg,
                         "radius_m": t.radius_m, "degree": t.degree, "vel_north_mps": t.vel_north_mps,
                         "vel_east_mps": t.vel_east_mps, "observed_wall_s": wall_s - (now_s - t.stamp_s)}
                        for t in threats],
            "targets": {str(s): {"lat_deg": g.lat_deg, "lon_deg": g.lon_deg, "alt_m": g.alt_m,
                                 "loiter_radius_m": g.loiter_radius_m} for s, g in by_system},
            "zones": [zone_to_json(z) for z in zones],
        }
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        with open(tmp, "w") as f:
            json.dump(data, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def load(self, now_s: float, wall_s: float, adsb_stale_s: float, max_count: int) -> Restored | None:
        """The saved picture (None without a file). A damaged file is logged and ignored — the
        bridge then starts empty, as it would without one — never fatal."""
        try:
            data = json.loads(self.path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as exc:
            log.error("threat picture %s unreadable (%s): starting without it", self.path, exc)
            return None
        try:
            return self._parse(data, now_s, wall_s, adsb_stale_s, max_count)
        except (KeyError, TypeError, ValueError) as exc:
            log.error("threat picture %s malformed (%s): starting without it", self.path, exc)
            return None

    @staticmethod
    def _parse(data: Any, now_s: float, wall_s: float, adsb_stale_s: float, max_count: int) -> Restored:
        if data.get("format") not in READABLE:
            raise ValueError(f"format {data.get('format')!r}, expected one of {READABLE}")
        threats, forgotten = [], 0
        for t in data["threats"][:max_count]:
            age = wall_s - float(t["observed_wall_s"])
            if t["source"] not in KEPT_SOURCES:
                continue
            if t["source"] == "adsb" and age > adsb_stale_s:
                forgotten += 1
                continue
            values = [float(t[k]) for k in ("lat_deg", "lon_deg", "radius_m", "degree", "vel_north_mps", "vel_east_mps")]
            if not all(math.isfinite(v) for v in values) or values[2] <= 0:
                raise ValueError(f"threat {t.get('key')!r} has invalid numbers")
            threats.append(ThreatTrack(key=str(t["key"]), source=str(t["source"]), lat_deg=values[0],
                                       lon_deg=values[1], radius_m=values[2], degree=values[3],
                                       vel_north_mps=values[4], vel_east_mps=values[5], stamp_s=now_s - age))
        found = {"0": data["target"]} if data.get("target") is not None else dict(data.get("targets") or {})
        targets = {}
        for system, g in found.items():
            values = [float(g[k]) for k in ("lat_deg", "lon_deg", "alt_m", "loiter_radius_m")]
            if not all(math.isfinite(v) for v in values) or not 0 <= int(system) <= 255:
                raise ValueError(f"target of vehicle {system!r} has invalid numbers")
            targets[int(system)] = Target(*values)
        zones = tuple(zone_from_json(z) for z in data.get("zones", [])[:max_count])
        return Restored(tuple(threats), targets, forgotten, tuple(z for z in zones if z.source in KEPT_ZONE_SOURCES))


@dataclass(frozen=True)
class TargetChoice:
    """The target a (re)started bridge flies to, where it came from (LAV_TARGET_ORIGIN), and the
    last run's saved target when ``--target`` replaced it."""

    target: Target | None
    origin: int
    saved_unused: Target | None = None


def choose_target(explicit: Target | None, configured: Target | None, saved: Target | None) -> TargetChoice:
    """``--target`` > the last run's saved target > the config's ``[target]``."""
    if explicit is not None:
        unused = saved if saved is not None and (saved.lat_deg, saved.lon_deg) != (explicit.lat_deg, explicit.lon_deg) \
            else None
        return TargetChoice(explicit, ORIGIN_COMMAND_LINE, unused)
    if saved is not None:
        return TargetChoice(saved, ORIGIN_RESTORED)
    if configured is not None:
        return TargetChoice(configured, ORIGIN_CONFIG)
    return TargetChoice(None, ORIGIN_UNKNOWN)


def legacy_state(security: Any, folder: str) -> Path | None:
    """The folder of the key file when it holds state files of the earlier default (beside the key)
    and the configured ``folder`` holds none: the bridge says so at start rather than start afresh
    in silence (a fresh signing state accepts a minute of replays)."""
    if not security.key_file or not folder:
        return None
    key = Path(security.key_file).expanduser()
    old, new = key.parent, Path(folder).expanduser()
    if old.resolve() == new.resolve():
        return None
    names = ("world.json", f"{key.name}.listen.signing.json", f"{key.name}.vehicle.signing.json")
    if any((old / n).exists() for n in names) and not any((new / n).exists() for n in names):
        return old
    return None


def zone_to_json(zone: ZoneTrack) -> dict[str, Any]:
    return {"key": zone.key, "source": zone.source, "inclusion": zone.inclusion,
            "vertices": [list(v) for v in zone.vertices], "centre": None if zone.centre is None else list(zone.centre),
            "radius_m": zone.radius_m, "name": zone.name}


def zone_from_json(z: Any) -> ZoneTrack:
    """One kept zone (a ValueError when its numbers are not finite: the file is then not used)."""
    vertices = tuple((float(v[0]), float(v[1])) for v in z["vertices"])
    centre = None if z.get("centre") is None else (float(z["centre"][0]), float(z["centre"][1]))
    values = [c for v in vertices for c in v] + (list(centre) if centre else []) + [float(z["radius_m"])]
    if not all(math.isfinite(v) for v in values) or (centre is None and len(vertices) < 3):
        raise ValueError(f"zone {z.get('key')!r} has invalid numbers")
    return ZoneTrack(key=str(z["key"]), source=str(z["source"]), inclusion=bool(z["inclusion"]), vertices=vertices,
                     centre=centre, radius_m=float(z["radius_m"]), name=str(z.get("name", "")))
