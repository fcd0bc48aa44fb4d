"""Mission items as frozen values, their validation and comparison, and QGC WPL 110 files.

A :class:`MissionItem` is the content of one MISSION_ITEM_INT: lat/lon in degE7 (rounded, never
truncated), altitude in metres in the item's frame (default MAV_FRAME_GLOBAL_RELATIVE_ALT_INT).
Float fields are normalised to float32 on construction, so an item survives a round trip over the
wire unchanged.

Autopilots do not hand back exactly what they were given: ArduPilot reports downloaded items with
the float frame codes (3 for an item uploaded as 6, 0 for home) and stores some parameters as
integers. :func:`same_mission` therefore compares by meaning (command, frame family, parameters,
position to 1e-7 degrees, altitude to 1 cm), never by raw frame code. :func:`item_problem` says why
an item cannot be sent (non-finite, out of range, not packable) before any transfer starts.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from lavlink.mavlink.dialects.lavlink_v20 import (
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    MAV_MISSION_TYPE_RALLY,
)

#: The float frame code of each global frame family and its _INT twin: the same meaning (absolute,
#: relative to home, relative to terrain), x/y in degrees (float) or degE7 (_INT).
_FLOAT_TO_INT_FRAME = {
    MAV_FRAME_GLOBAL: MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT: MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT: MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}
_INT_TO_FLOAT_FRAME = {v: k for k, v in _FLOAT_TO_INT_FRAME.items()}
GLOBAL_FRAMES = frozenset(_FLOAT_TO_INT_FRAME) | frozenset(_FLOAT_TO_INT_FRAME.values())

#: ArduPilot's limit on a stored altitude (AP_Common/Location.h, LOCATION_ALT_MAX_M)
MAX_ALT_M = 83_000.0
_LIMITS = {"seq": (0, 65535), "command": (0, 65535), "frame": (0, 255), "current": (0, 255),
           "autocontinue": (0, 255), "lat_e7": (-2**31, 2**31 - 1), "lon_e7": (-2**31, 2**31 - 1)}
_FLOAT32_MAX = 3.4028234663852886e38

WPL_HEADER = "QGC WPL 110"


class MissionType(enum.IntEnum):
    """MAV_MISSION_TYPE: which of the vehicle's independent plans a transfer is about."""

    MISSION = MAV_MISSION_TYPE_MISSION
    FENCE = MAV_MISSION_TYPE_FENCE
    RALLY = MAV_MISSION_TYPE_RALLY


def _f32(value: float) -> float:
    value = float(value)
    if math.isfinite(value) and abs(value) > _FLOAT32_MAX:
        raise ValueError(f"{value:g} does not fit a 32-bit float")
    return struct.unpack("<f", struct.pack("<f", value))[0]


def deg_to_e7(deg: float) -> int:
    """Degrees to degE7, rounded (``int(47.41 * 1e7)`` would give 474099999)."""
    return round(deg * 1e7)


def frame_family(frame: int) -> int:
    """The frame code that stands for ``frame``'s meaning: the _INT code for every global frame."""
    return _FLOAT_TO_INT_FRAME.get(frame, frame)


def float_frame(frame: int) -> int:
    """The float code of a global frame, _INT or not (3 for 6 and for 3); other frames unchanged.
    What WPL files hold, and what ArduPilot reports on download."""
    return _INT_TO_FLOAT_FRAME.get(frame_family(frame), frame)


@dataclass(frozen=True)
class MissionItem:
    """One mission item (the fields of MISSION_ITEM_INT except the addressing)."""

    seq: int
    command: int
    lat_e7: int = 0
    lon_e7: int = 0
    alt_m: float = 0.0
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    current: int = 0
    autocontinue: int = 1
    mission_type: MissionType = field(default=MissionType.MISSION)

    def __post_init__(self) -> None:
        for name in ("alt_m", "param1", "param2", "param3", "param4"):
            object.__setattr__(self, name, _f32(getattr(self, name)))
        for name in ("seq", "command", "lat_e7", "lon_e7", "frame", "current", "autocontinue"):
            object.__setattr__(self, name, int(getattr(self, name)))
        object.__setattr__(self, "mission_type", MissionType(self.mission_type))

    @classmethod
    def waypoint(cls, seq: int, lat_deg: float, lon_deg: float, alt_m: float, acceptance_m: float = 0.0) -> MissionItem:
        """A MAV_CMD_NAV_WAYPOINT at a position given in degrees."""
        return cls(seq, MAV_CMD_NAV_WAYPOINT, deg_to_e7(lat_deg), deg_to_e7(lon_deg), alt_m, param2=acceptance_m)

    @classmethod
    def loiter(cls, seq: int, lat_deg: float, lon_deg: float, alt_m: float, radius_m: float, clockwise: bool = True) -> MissionItem:
        """A MAV_CMD_NAV_LOITER_UNLIM (param3: radius, positive = clockwise)."""
        return cls(
            seq,
            MAV_CMD_NAV_LOITER_UNLIM,
            deg_to_e7(lat_deg),
            deg_to_e7(lon_deg),
            alt_m,
            param3=abs(radius_m) if clockwise else -abs(radius_m),
        )

    @property
    def lat_deg(self) -> float:
        return self.lat_e7 / 1e7

    @property
    def lon_deg(self) -> float:
        return self.lon_e7 / 1e7

    def with_seq(self, seq: int) -> MissionItem:
        return replace(self, seq=seq)

    def to_message(self, mav: Any, target_system: int, target_component: int) -> Any:
        """A MISSION_ITEM_INT message object of the dialect module ``mav``.

        A global frame goes out as its _INT code: in MISSION_ITEM_INT x/y are degE7 whatever the
        code says, and the _INT code is the one every autopilot reads that way.
        """
        return mav.MAVLink_mission_item_int_message(
            target_system,
            target_component,
            self.seq,
            frame_family(self.frame),
            self.command,
            self.current,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.lat_e7,
            self.lon_e7,
            self.alt_m,
            int(self.mission_type),
        )

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """From a MISSION_ITEM_INT, or a legacy float MISSION_ITEM (frames and lat/lon converted)."""
        frame = int(msg.frame)
        if msg.get_type() == "MISSION_ITEM":
            lat, lon = deg_to_e7(msg.x), deg_to_e7(msg.y)
            frame = _FLOAT_TO_INT_FRAME.get(frame, frame)
        else:
            lat, lon = int(msg.x), int(msg.y)
        return cls(
            seq=msg.seq,
            command=msg.command,
            lat_e7=lat,
            lon_e7=lon,
            alt_m=msg.z,
            param1=msg.param1,
            param2=msg.param2,
            param3=msg.param3,
            param4=msg.param4,
            frame=frame,
            current=msg.current,
            autocontinue=msg.autocontinue,
            mission_type=MissionType(getattr(msg, "mission_type", MAV_MISSION_TYPE_MISSION)),
        )


def check_sequence(items: Sequence[MissionItem]) -> bool:
    """True when the items are numbered 0..n-1 in order and share one mission type."""
    return all(it.seq == i for i, it in enumerate(items)) and len({it.mission_type for it in items}) <= 1


def item_problem(item: MissionItem) -> str | None:
    """Why ``item`` cannot go into a MISSION_ITEM_INT, or None: every number finite and packable,
    a global position within ±90° / ±180°, an altitude an autopilot can store."""
    for name, (lo, hi) in _LIMITS.items():
        value = getattr(item, name)
        if not lo <= value <= hi:
            return f"{name} = {value} is outside {lo}..{hi}"
    for name in ("param1", "param2", "param3", "param4", "alt_m"):
        value = getattr(item, name)
        if not math.isfinite(value):
            return f"{name} is {value} (every number must be finite)"
    if item.frame in GLOBAL_FRAMES:
        if not -90.0 <= item.lat_deg <= 90.0:
            return f"latitude {item.lat_deg:.7f} is outside -90..90 degrees"
        if not -180.0 <= item.lon_deg <= 180.0:
            return f"longitude {item.lon_deg:.7f} is outside -180..180 degrees"
        if abs(item.alt_m) >= MAX_ALT_M:
            return f"altitude {item.alt_m:g} m is beyond {MAX_ALT_M:g} m"
    return None


def _same_param(a: float, b: float) -> bool:
    return a == b or abs(a - b) <= 1e-5 * max(1.0, abs(a), abs(b))


def same_meaning(a: MissionItem, b: MissionItem) -> bool:
    """Whether two items tell the vehicle the same thing: command, frame family, parameters,
    position to 1e-7 degrees and altitude to 1 cm (seq, ``current`` and ``autocontinue`` aside:
    vehicles set those themselves on download)."""
    if a.command != b.command or a.mission_type != b.mission_type or frame_family(a.frame) != frame_family(b.frame):
        return False
    if not all(_same_param(getattr(a, p), getattr(b, p)) for p in ("param1", "param2", "param3", "param4")):
        return False
    if a.frame in GLOBAL_FRAMES:
        return (abs(a.lat_e7 - b.lat_e7) <= 1 and abs(a.lon_e7 - b.lon_e7) <= 1
                and abs(a.alt_m - b.alt_m) <= 0.01 + 1e-6 * abs(a.alt_m))
    return a.lat_e7 == b.lat_e7 and a.lon_e7 == b.lon_e7 and _same_param(a.alt_m, b.alt_m)


def same_mission(on_vehicle: Sequence[MissionItem], planned: Sequence[MissionItem], *,
                 home_at_seq0: bool = False) -> bool:
    """Whether the vehicle holds ``planned``, item by item by meaning. An autopilot that keeps home
    at seq 0 (ArduPilot) replaces the uploaded placeholder with its own home, so there seq 0 is not
    compared."""
    if len(on_vehicle) != len(planned):
        return False
    first = 1 if home_at_seq0 else 0
    return all(same_meaning(a, b) for a, b in zip(on_vehicle[first:], planned[first:]))


# --- QGC WPL 110 ---------------------------------------------------------------------------


class WplError(ValueError):
    """A waypoint file that is not QGC WPL 110."""


def _fmt(value: float) -> str:
    return repr(float(value)) if not math.isnan(value) else "nan"


def format_wpl(items: Sequence[MissionItem]) -> str:
    """QGC WPL 110 text. Every global frame is written with its float code and degrees (0/5 as 0,
    3/6 as 3, 10/11 as 10), as QGroundControl, MAVProxy and MAVWPLoader read it."""
    lines = [WPL_HEADER]
    for it in items:
        if it.frame in GLOBAL_FRAMES:
            frame = float_frame(it.frame)
            lat, lon = f"{it.lat_e7 / 1e7:.7f}", f"{it.lon_e7 / 1e7:.7f}"
        else:
            frame, lat, lon = it.frame, str(it.lat_e7), str(it.lon_e7)
        cols = [
            str(it.seq), str(it.current), str(frame), str(it.command),
            _fmt(it.param1), _fmt(it.param2), _fmt(it.param3), _fmt(it.param4),
            lat, lon, _fmt(it.alt_m), str(it.autocontinue),
        ]
        lines.append("\t".join(cols))
    return "\n".join(lines) + "\n"


def write_wpl(path: Path | str, items: Sequence[MissionItem]) -> None:
    Path(path).write_text(format_wpl(items))


def parse_wpl(text: str, mission_type: MissionType = MissionType.MISSION) -> tuple[MissionItem, ...]:
    """Items of a QGC WPL 110 text (float frames 0/3/10 become 5/6/11, degrees become degE7).

    Every row is checked (:func:`item_problem`) and numbered 0, 1, … in order: a bad row raises
    :class:`WplError` naming its line, before anything could be sent.
    """
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines or not lines[0].strip().startswith("QGC WPL 110"):
        raise WplError("not a QGC WPL 110 file (first line must be 'QGC WPL 110')")
    items = []
    for lineno, line in enumerate(lines[1:], start=2):
        cols = line.split()
        if len(cols) != 12:
            raise WplError(f"line {lineno}: expected 12 columns, got {len(cols)}")
        try:
            seq, current, frame, command = (int(c) for c in cols[:4])
            p1, p2, p3, p4, x, y, z = (float(c) for c in cols[4:11])
            autocontinue = int(cols[11])
        except ValueError as exc:
            raise WplError(f"line {lineno}: {exc}") from None
        if not all(math.isfinite(v) for v in (x, y)):
            raise WplError(f"line {lineno}: x/y must be finite numbers, got {cols[8]} {cols[9]}")
        if frame in GLOBAL_FRAMES:
            if not (-90.0 <= x <= 90.0 and -180.0 <= y <= 180.0):
                raise WplError(f"line {lineno}: position {cols[8]}, {cols[9]} is not a latitude/longitude "
                               "in degrees (-90..90, -180..180)")
            frame, lat, lon = frame_family(frame), deg_to_e7(x), deg_to_e7(y)
        else:
            lat, lon = round(x), round(y)
        try:
            item = MissionItem(seq, command, lat, lon, z, p1, p2, p3, p4, frame, current, autocontinue, mission_type)
        except (ValueError, OverflowError) as exc:
            raise WplError(f"line {lineno}: {exc}") from None
        problem = item_problem(item)
        if problem is not None:
            raise WplError(f"line {lineno}: {problem}")
        if item.seq != len(items):
            raise WplError(f"line {lineno}: index {item.seq}, expected {len(items)} (rows are numbered 0, 1, … in order)")
        items.append(item)
    return tuple(items)


def read_wpl(path: Path | str, mission_type: MissionType = MissionType.MISSION) -> tuple[MissionItem, ...]:
    return parse_wpl(Path(path).read_text(), mission_type)


__all__ = [
    "MissionItem", "MissionType", "WplError", "check_sequence", "deg_to_e7", "float_frame", "format_wpl", "frame_family",
    "item_problem", "parse_wpl", "read_wpl", "same_meaning", "same_mission", "write_wpl",
]
