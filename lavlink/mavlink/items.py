"""Mission items as frozen values, and QGC WPL 110 files.

A :class:`MissionItem` is the content of one MISSION_ITEM_INT: lat/lon in degE7 (rounded, never
truncated), altitude in metres in the item's frame (default MAV_FRAME_GLOBAL_RELATIVE_ALT_INT).
Float fields are normalised to float32 on construction, so an item survives a round trip over the
wire unchanged and equality means "the vehicle holds the same plan" (NaN params, as PX4 uses them,
compare unequal; lavlink never writes NaN).
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11
MAV_FRAME_MISSION = 2

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = 5004

# WPL files hold float lat/lon in these frames; on the wire they are the _INT frames.
_FLOAT_TO_INT_FRAME = {
    MAV_FRAME_GLOBAL: MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT: MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT: MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}
_INT_TO_FLOAT_FRAME = {v: k for k, v in _FLOAT_TO_INT_FRAME.items()}
_GLOBAL_INT_FRAMES = frozenset(_FLOAT_TO_INT_FRAME.values())

WPL_HEADER = "QGC WPL 110"


class MissionType(enum.IntEnum):
    """MAV_MISSION_TYPE: which of the vehicle's independent plans a transfer is about."""

    MISSION = 0
    FENCE = 1
    RALLY = 2


def _f32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", float(value)))[0]


def deg_to_e7(deg: float) -> int:
    """Degrees to degE7, rounded (``int(47.41 * 1e7)`` would give 474099999)."""
    return round(deg * 1e7)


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
        """A MISSION_ITEM_INT message object of the dialect module ``mav``."""
        return mav.MAVLink_mission_item_int_message(
            target_system,
            target_component,
            self.seq,
            self.frame,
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
            mission_type=MissionType(getattr(msg, "mission_type", 0)),
        )


def check_sequence(items: Sequence[MissionItem]) -> bool:
    """True when the items are numbered 0..n-1 in order and share one mission type."""
    return all(it.seq == i for i, it in enumerate(items)) and len({it.mission_type for it in items}) <= 1


def renumber(items: Iterable[MissionItem]) -> tuple[MissionItem, ...]:
    return tuple(it.with_seq(i) for i, it in enumerate(items))


def same_plan(a: Sequence[MissionItem], b: Sequence[MissionItem]) -> bool:
    """Equality ignoring the ``current`` flag (vehicles set it on download, GCSs on upload)."""
    return len(a) == len(b) and all(replace(x, current=0) == replace(y, current=0) for x, y in zip(a, b))


# --- QGC WPL 110 ---------------------------------------------------------------------------


class WplError(ValueError):
    """A waypoint file that is not QGC WPL 110."""


def _fmt(value: float) -> str:
    return repr(float(value)) if not math.isnan(value) else "nan"


def format_wpl(items: Sequence[MissionItem]) -> str:
    """QGC WPL 110 text: global _INT frames are written as the float frames with degrees."""
    lines = [WPL_HEADER]
    for it in items:
        if it.frame in _GLOBAL_INT_FRAMES:
            frame, lat, lon = _INT_TO_FLOAT_FRAME[it.frame], f"{it.lat_e7 / 1e7:.7f}", f"{it.lon_e7 / 1e7:.7f}"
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
    """Items of a QGC WPL 110 text (float frames 0/3/10 become 5/6/11, degrees become degE7)."""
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
        if frame in _FLOAT_TO_INT_FRAME:
            frame, lat, lon = _FLOAT_TO_INT_FRAME[frame], deg_to_e7(x), deg_to_e7(y)
        elif frame in _GLOBAL_INT_FRAMES:
            lat, lon = deg_to_e7(x), deg_to_e7(y)
        else:
            lat, lon = round(x), round(y)
        items.append(MissionItem(seq, command, lat, lon, z, p1, p2, p3, p4, frame, current, autocontinue, mission_type))
    return tuple(items)


def read_wpl(path: Path | str, mission_type: MissionType = MissionType.MISSION) -> tuple[MissionItem, ...]:
    return parse_wpl(Path(path).read_text(), mission_type)


__all__ = [
    "MissionItem", "MissionType", "WplError", "check_sequence", "deg_to_e7", "format_wpl",
    "parse_wpl", "read_wpl", "renumber", "same_plan", "write_wpl",
]
