"""What a fleet really flew: each vehicle's track from its GLOBAL_POSITION_INTs, and how close they came.

The separation that counts is the flown one, not the planned one. A bridge's tlog holds every
GLOBAL_POSITION_INT each vehicle sent, stamped when the bridge received it; :func:`flown_tracks`
reads them back per system id, and :func:`closest_flown` puts every pair on one time grid and finds
the moment they were nearest. The demo, the fleet benchmark and the tests measure with these.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lavlink.foundations.geo import LocalFrame
from lavlink.replay.tlog_reader import TlogReader

GRID_S = 0.1


@dataclass(frozen=True, eq=False)
class Track:
    """One vehicle's flown positions: times (s, the log's clock) and east/north metres in ``frame``."""

    system: int
    t_s: np.ndarray
    en_m: np.ndarray

    def at(self, t_s: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(t_s, self.t_s, self.en_m[:, 0]), np.interp(t_s, self.t_s, self.en_m[:, 1])])


@dataclass(frozen=True)
class Closest:
    """The nearest two vehicles came at one moment."""

    a: int
    b: int
    distance_m: float
    t_s: float           # on the log's clock


def flown_tracks(tlog: Path | str, frame: LocalFrame, systems: set[int] | None = None,
                 component: int = 1) -> dict[int, Track]:
    """Every vehicle's track in ``tlog`` (GLOBAL_POSITION_INT from component ``component``)."""
    reader = TlogReader(tlog)
    raw: dict[int, list[tuple[float, float, float]]] = {}
    (gpi,) = reader.ids(["GLOBAL_POSITION_INT"])
    for f in reader.frames():
        if f.msg_id != gpi or f.source[1] != component or (systems is not None and f.source[0] not in systems):
            continue
        msg = reader.decode(f)
        if msg is not None:
            raw.setdefault(f.source[0], []).append((f.timestamp_s, msg.lat / 1e7, msg.lon / 1e7))
    tracks = {}
    for system, rows in raw.items():
        arr = np.array(sorted(rows))
        e, n = frame.to_enu(arr[:, 1], arr[:, 2])
        tracks[system] = Track(system, arr[:, 0], np.column_stack([e, n]))
    return tracks


def closest_flown(tracks: Mapping[int, Track], grid_s: float = GRID_S) -> Closest | None:
    """The closest two tracks came, on a common grid of their overlapping time (None: fewer than two)."""
    best: Closest | None = None
    systems = sorted(tracks)
    for i, a in enumerate(systems):
        for b in systems[i + 1:]:
            ta, tb = tracks[a], tracks[b]
            lo, hi = max(ta.t_s[0], tb.t_s[0]), min(ta.t_s[-1], tb.t_s[-1])
            if hi <= lo:
                continue
            t = np.arange(lo, hi, grid_s)
            d = np.hypot(*(ta.at(t) - tb.at(t)).T)
            k = int(np.argmin(d))
            if best is None or d[k] < best.distance_m:
                best = Closest(a, b, float(d[k]), float(t[k]))
    return best


def distance_to(track: Track, point_en_m: tuple[float, float]) -> float:
    """How close a track came to a point (e.g. its target)."""
    return float(np.min(np.hypot(*(track.en_m - np.asarray(point_en_m)).T))) if len(track.en_m) else math.inf
