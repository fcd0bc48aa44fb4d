"""The SITL vehicle's flight: a deterministic kinematic fixed-wing flying a stored mission.

:class:`FlightModel` advances in fixed 50 ms steps of simulated time (the same missions given at the
same steps give the same flight): constant speed, a turn rate bounded by the bank angle, bounded
climb. It flies its *active* item, a copy taken from the mission storage when it starts the item;
on an autopilot that writes uploads in place (ArduPilot) a later write does not change the active
item until the vehicle moves on and reads the storage again, which may then hold a partial
mission. The model records every span of simulated time during which it flew, in AUTO, an item read
from a partial mission (:attr:`partial_spans`).

Modes: ``auto`` flies the mission, ``hold`` circles where the mode was entered, ``rtl`` circles
home. A mission that runs out switches to RTL where the profile says so (ArduPlane), else the
vehicle circles its last point.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import pymap3d

from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_NAV_LAST,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
)
from lavlink.mavlink.items import MissionItem

GRAVITY = 9.80665
STEP_S = 0.05  # simulated seconds per model step
_NAV_COMMANDS = range(MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAST + 1)   # every NAV command id, NAV_LAST included
_RELATIVE_FRAMES = {MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


@dataclass(frozen=True)
class FlightSettings:
    home: tuple[float, float, float]   # lat deg, lon deg, alt m AMSL
    speed_mps: float
    start_alt_m: float
    loiter_radius_m: float
    bank_deg: float
    climb_mps: float
    home_at_seq0: bool
    rtl_at_mission_end: bool


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class Nav:
    """A mission item as the model flies it: a point in east/north/up metres around home."""

    seq: int
    kind: str  # "waypoint", "loiter", "skip"
    east_m: float
    north_m: float
    up_m: float
    radius_m: float
    clockwise: bool
    partial: bool = False   # read from a partial (half-written) mission


class FlightModel:
    """The vehicle's state and its mission logic; ``store()`` returns (items, complete)."""

    def __init__(self, settings: FlightSettings, store: Callable[[], tuple[Sequence[MissionItem], bool]]) -> None:
        self.settings = settings
        self.store = store
        self.turn_rate_rps = GRAVITY * math.tan(math.radians(settings.bank_deg)) / settings.speed_mps
        self.turn_radius_m = settings.speed_mps / self.turn_rate_rps
        self.time_s = 0.0
        self.east_m, self.north_m, self.up_m = settings.loiter_radius_m, 0.0, settings.start_alt_m
        self.heading_rad = math.pi  # southward on the east side: clockwise around home
        self.mode = "auto"
        self.active: Nav | None = None   # the item being flown (None: no mission, circling)
        self.complete = False            # the mission ran out
        self._arrived = False            # reached the active loiter (reported once)
        self._circle = Nav(-1, "loiter", 0.0, 0.0, settings.start_alt_m, settings.loiter_radius_m, True)
        self.partial_spans: list[list[float]] = []   # [start, end] simulated seconds; end = inf while open

    # -- what is reported --
    @property
    def current(self) -> int:
        return self.active.seq if self.active is not None else 0

    @property
    def first_seq(self) -> int:
        return 1 if self.settings.home_at_seq0 else 0

    # -- mission events --
    def mission_replaced(self) -> None:
        """An atomic autopilot switched to a new plan: fly the same index of it at once (clamped)."""
        items, _ = self.store()
        self.complete, self._arrived = False, False
        if len(items) <= self.first_seq:
            self.active = None
            self._circle = self._circle_here()
            return
        had = self.active is not None
        seq = min(max(self.current if had else self.first_seq, self.first_seq), len(items) - 1)
        self._start(seq)

    def mission_cleared(self) -> None:
        self.active, self.complete = None, False
        self._circle = self._circle_here()

    def set_current(self, seq: int) -> bool:
        """DO_SET_MISSION_CURRENT: read item ``seq`` (seq 0 on ArduPilot means the first item)."""
        items, _ = self.store()
        if self.settings.home_at_seq0 and seq == 0:
            seq = 1
        if not self.first_seq <= seq < len(items):
            return False
        self.complete = False
        self._start(seq)
        return True

    def set_mode(self, mode: str) -> None:
        if mode == self.mode:
            return
        if mode == "hold":
            self._circle = self._circle_here()
        elif mode == "rtl":
            self._circle = Nav(-1, "loiter", 0.0, 0.0, self.up_m, self.settings.loiter_radius_m, True)
        elif mode == "auto" and self.active is not None and not self.complete:
            # AP_Mission::resume: the active item is read again from storage ("cache coherence")
            items, _ = self.store()
            self._start(self.active.seq if self.active.seq < len(items) else self.first_seq, strict=False)
        self.mode = mode
        self._account()

    # -- reading the storage --
    def _start(self, seq: int, strict: bool = True) -> None:
        items, complete = self.store()
        if not 0 <= seq < len(items):
            if strict:
                raise IndexError(seq)
            self.active = None
            return
        self.active = self._to_nav(items[seq], partial=not complete)
        self._arrived = False
        self._skip_non_nav()
        self._account()

    def _to_nav(self, it: MissionItem, partial: bool) -> Nav:
        lat0, lon0, alt0 = self.settings.home
        up = it.alt_m if it.frame in _RELATIVE_FRAMES else it.alt_m - alt0
        if it.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return Nav(it.seq, "loiter", 0.0, 0.0, self.up_m, self.settings.loiter_radius_m, True, partial)
        if it.command not in _NAV_COMMANDS or it.frame == MAV_FRAME_MISSION:
            return Nav(it.seq, "skip", 0.0, 0.0, 0.0, 0.0, True, partial)
        east, north, _ = pymap3d.geodetic2enu(it.lat_deg, it.lon_deg, alt0, lat0, lon0, alt0)
        if it.command == MAV_CMD_NAV_LOITER_UNLIM:
            radius = abs(it.param3) or self.settings.loiter_radius_m
            return Nav(it.seq, "loiter", float(east), float(north), up, max(radius, self.turn_radius_m),
                       it.param3 >= 0, partial)
        # other NAV commands (takeoff, land, loiter turns/time) are flown as waypoints
        return Nav(it.seq, "waypoint", float(east), float(north), up, max(it.param2, self.turn_radius_m), True, partial)

    def _skip_non_nav(self) -> None:
        for _ in range(10_000):
            if self.active is None or self.active.kind != "skip":
                return
            self._advance()

    def _advance(self) -> None:
        assert self.active is not None
        items, complete = self.store()
        nxt = self.active.seq + 1
        if nxt < len(items):
            self.active = self._to_nav(items[nxt], partial=not complete)
            self._arrived = False
        elif self.settings.rtl_at_mission_end:
            self.complete = True
            self.set_mode("rtl")     # ArduPlane: "Mission complete, changing mode to RTL"
        else:
            last = self.active
            self.active = Nav(last.seq, "loiter", last.east_m, last.north_m, last.up_m,
                              self.settings.loiter_radius_m, True, last.partial)
            self._arrived = True
            self.complete = True
        self._account()

    def _circle_here(self) -> Nav:
        return Nav(-1, "loiter", self.east_m, self.north_m, self.up_m, self.settings.loiter_radius_m, True)

    def _account(self) -> None:
        """Open or close the span of flying a partial mission in AUTO."""
        flying_partial = self.mode == "auto" and self.active is not None and self.active.partial
        is_open = bool(self.partial_spans) and math.isinf(self.partial_spans[-1][1])
        if flying_partial and not is_open:
            self.partial_spans.append([self.time_s, math.inf])
        elif not flying_partial and is_open:
            self.partial_spans[-1][1] = self.time_s

    @property
    def target(self) -> Nav:
        if self.mode != "auto" or self.active is None:
            return self._circle
        return self.active

    # -- dynamics --
    def step(self) -> list[int]:
        """Advance STEP_S of simulated time; returns the seqs reached during it."""
        reached: list[int] = []
        tgt = self.target
        de, dn = tgt.east_m - self.east_m, tgt.north_m - self.north_m
        dist = math.hypot(de, dn)
        if tgt.kind == "loiter" or self.complete:
            # vector field: straight in from far away, tangent on the circle (clockwise +)
            theta = math.atan2(-de, -dn)  # bearing from centre to vehicle
            sign = 1.0 if tgt.clockwise else -1.0
            desired = theta + sign * (math.pi / 2 + math.atan(2.0 * (dist - tgt.radius_m) / tgt.radius_m))
            if not self._arrived and dist <= tgt.radius_m * 1.05 and tgt.seq >= 0 and not self.complete:
                self._arrived = True
                reached.append(tgt.seq)
        else:
            desired = math.atan2(de, dn)
            if dist <= tgt.radius_m:
                reached.append(tgt.seq)
                self._advance()
                self._skip_non_nav()
        limit = self.turn_rate_rps * STEP_S
        self.heading_rad = _wrap(self.heading_rad + max(-limit, min(limit, _wrap(desired - self.heading_rad))))
        v = self.settings.speed_mps
        self.east_m += v * math.sin(self.heading_rad) * STEP_S
        self.north_m += v * math.cos(self.heading_rad) * STEP_S
        climb = self.settings.climb_mps * STEP_S
        self.up_m += max(-climb, min(climb, tgt.up_m - self.up_m))
        self.time_s += STEP_S
        return reached

    def geodetic(self) -> tuple[float, float, float]:
        """(lat deg, lon deg, altitude above home m)."""
        lat0, lon0, alt0 = self.settings.home
        lat, lon, _ = pymap3d.enu2geodetic(self.east_m, self.north_m, 0.0, lat0, lon0, alt0)
        return float(lat), float(lon), self.up_m
