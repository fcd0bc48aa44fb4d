"""Zones: airspace as it is drawn — polygon no-fly zones and the operating area — in map units.

A :class:`Zone` is a simple polygon (or a circle) with a **margin**: the planner keeps every leg at
least ``margin`` away from it (``planner.margin_m`` in the bridge, as for the threats).

- An **exclusion** zone is hard no-fly: the forbidden set is the polygon and every point within
  ``margin`` of it (the polygon grown by a disc: straight offset edges, rounded convex corners).
- An **inclusion** zone is the operating area: every leg must stay inside it, at least ``margin``
  from its boundary. At most one is planned with (ArduPilot and PX4 fences may hold several; the
  bridge refuses the second and names it).
- Exclusion *circles* are planned as threat circles (:mod:`lavlink.plan.scenario`), exactly as
  before: a threat is already infeasible to enter. An inclusion circle is a zone here.

Touching is allowed (the threats' gate is strict too): a leg at exactly ``margin`` is clear.

This module holds the zones' validation (:func:`zone_problem`: a simple polygon of at least 3
finite vertices, not self-intersecting, within the planning area, at most ``max_vertices``), the
reference geometry that every route check uses segment by segment (:func:`segment_blocked`, plain
numpy, the oracle of the compiled kernels in :mod:`lavlink.plan.zone_kernels`), and
:class:`ZoneTable`, the zones as flat arrays for those kernels.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from lavlink.plan.geometry import Array

Point = tuple[float, float]

#: kinds of :class:`ZoneTable` rows (the kernels branch on them)
EXCLUSION_POLYGON, INCLUSION_POLYGON, INCLUSION_CIRCLE = 0, 1, 2
MAX_VERTICES = 100
#: a polygon whose area is below this fraction of its bounding box's squared size is degenerate
MIN_AREA_FRACTION = 1e-9


@dataclass(frozen=True)
class Zone:
    """A polygon (``vertices``, either orientation, not closed: the last vertex joins the first) or,
    with ``radius > 0``, a circle round ``centre``; ``inclusion``: the operating area."""

    id: int
    vertices: tuple[Point, ...] = ()
    inclusion: bool = False
    margin: float = 0.0
    centre: Point | None = None
    radius: float = 0.0
    name: str = ""

    @property
    def is_circle(self) -> bool:
        return self.centre is not None

    @property
    def label(self) -> str:
        kind = "operating area" if self.inclusion else "no-fly zone"
        return f"{kind} {self.name or self.id}"

    def moved(self, shift: Callable[[Point], Point]) -> Zone:
        """The zone with every point mapped by ``shift`` (a change of frame)."""
        from dataclasses import replace

        return replace(self, vertices=tuple(shift(p) for p in self.vertices),
                       centre=None if self.centre is None else shift(self.centre))

    def with_margin(self, margin: float) -> Zone:
        from dataclasses import replace

        return replace(self, margin=margin)

    @cached_property
    def box(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) round the zone, grown by its margin."""
        pts = np.asarray([self.centre] if self.centre is not None else self.vertices, dtype=float).reshape(-1, 2)
        grow = self.margin + self.radius
        return (float(pts[:, 0].min()) - grow, float(pts[:, 0].max()) + grow,
                float(pts[:, 1].min()) - grow, float(pts[:, 1].max()) + grow)

    def contains(self, point: Point) -> bool:
        """True when ``point`` is forbidden by this zone (inside an exclusion zone or within its
        margin; outside an inclusion zone or within its margin of the boundary)."""
        return point_blocked(self, np.asarray(point, dtype=float))


# --- validation ------------------------------------------------------------------------------------

def _cross(o: Array, a: Array, b: Array) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _segments_intersect(p1: Array, p2: Array, q1: Array, q2: Array) -> bool:
    """Closed segments p1p2 and q1q2 share a point (collinear overlaps included)."""
    d1, d2 = _cross(q1, q2, p1), _cross(q1, q2, p2)
    d3, d4 = _cross(p1, p2, q1), _cross(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and d1 != 0 and d2 != 0 and ((d3 > 0) != (d4 > 0)) and d3 != 0 and d4 != 0:
        return True

    def on(a: Array, b: Array, c: Array, d: float) -> bool:
        return d == 0 and min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    return on(q1, q2, p1, d1) or on(q1, q2, p2, d2) or on(p1, p2, q1, d3) or on(p1, p2, q2, d4)


def self_intersection(vertices: Array) -> tuple[int, int] | None:
    """The first pair of edges (i, j) of the closed polygon that meet where they should not (edge i
    runs from vertex i to vertex i+1); None for a simple polygon."""
    v = np.asarray(vertices, dtype=float)
    m = len(v)
    for i in range(m):
        a, b = v[i], v[(i + 1) % m]
        for j in range(i + 1, m):
            c, d = v[j], v[(j + 1) % m]
            adjacent = j == i + 1 or (i == 0 and j == m - 1)
            if adjacent:
                # neighbours share one vertex; they must not fold back over each other
                shared, other_a, other_b = (b, a, d) if j == i + 1 else (a, b, c)
                if _cross(shared, other_a, other_b) == 0 and \
                        np.dot(other_a - shared, other_b - shared) > 0:
                    return i, j
                continue
            if _segments_intersect(a, b, c, d):
                return i, j
    return None


def signed_area(vertices: Array) -> float:
    """Positive for a counter-clockwise polygon."""
    v = np.asarray(vertices, dtype=float)
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def zone_problem(zone: Zone, extent: float = math.inf, max_vertices: int = MAX_VERTICES) -> str | None:
    """What is wrong with ``zone`` (one short phrase), or None when it can be planned with.

    ``extent``: every coordinate within this distance of the map origin (the planning area)."""
    if not (math.isfinite(zone.margin) and zone.margin >= 0):
        return "a margin that is not a finite number >= 0"
    if zone.is_circle:
        assert zone.centre is not None
        if not all(math.isfinite(c) for c in zone.centre) or not math.isfinite(zone.radius):
            return "a non-finite coordinate"
        if zone.radius <= 0:
            return "a radius that is not > 0"
        if any(abs(c) > extent for c in zone.centre) or zone.radius > 2 * extent:
            return "beyond the planning area"
        if zone.inclusion and zone.radius <= zone.margin:
            return "an operating area no larger than the margin"
        return None
    count = len(zone.vertices)
    if count < 3:
        return f"{count} vertices (a polygon needs at least 3)"
    if count > max_vertices:
        return f"{count} vertices (at most {max_vertices})"
    v = np.asarray(zone.vertices, dtype=float)
    if v.shape != (count, 2) or not np.all(np.isfinite(v)):
        return "a non-finite coordinate"
    if np.any(np.abs(v) > extent):
        return "beyond the planning area"
    if (np.diff(np.vstack([v, v[:1]]), axis=0) == 0).all(axis=1).any():
        return "two consecutive vertices at the same place"
    size = float(np.ptp(v, axis=0).max())
    rel = v - v[0]
    if np.abs(rel[:, 0, None] * rel[None, :, 1] - rel[:, 1, None] * rel[None, :, 0]).max() <= \
            MIN_AREA_FRACTION * size * size:
        return "no area (its vertices lie on a line)"
    hit = self_intersection(v)
    if hit is not None:
        return f"self-intersecting (edges {hit[0]} and {hit[1]} cross)"
    return None


# --- reference geometry (the oracle; every route check) --------------------------------------------

def _point_segment_d2(p: Array, a: Array, b: Array) -> float:
    ab = b - a
    t = float(np.dot(p - a, ab)) / max(float(np.dot(ab, ab)), 1e-300)
    t = min(max(t, 0.0), 1.0)
    d = a + t * ab - p
    return float(d[0] * d[0] + d[1] * d[1])


def _proper_crossing(a: Array, b: Array, c: Array, d: Array) -> bool:
    d1, d2 = _cross(c, d, a), _cross(c, d, b)
    d3, d4 = _cross(a, b, c), _cross(a, b, d)
    return ((d1 > 0 and d2 < 0) or (d1 < 0 and d2 > 0)) and ((d3 > 0 and d4 < 0) or (d3 < 0 and d4 > 0))


def segment_segment_d2(a: Array, b: Array, c: Array, d: Array) -> float:
    """Squared distance between segments ab and cd (0 when they cross)."""
    if _proper_crossing(a, b, c, d):
        return 0.0
    return min(_point_segment_d2(a, c, d), _point_segment_d2(b, c, d), _point_segment_d2(c, a, b),
               _point_segment_d2(d, a, b))


def inside_polygon(p: Array, vertices: Array) -> bool:
    """Crossing-number test (a point on the boundary may go either way)."""
    v = np.asarray(vertices, dtype=float)
    x, y = float(p[0]), float(p[1])
    inside = False
    j = len(v) - 1
    for i in range(len(v)):
        xi, yi = v[i]
        xj, yj = v[j]
        if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
            inside = not inside
        j = i
    return inside


def boundary_distance(p: Array, vertices: Array) -> float:
    v = np.asarray(vertices, dtype=float)
    return math.sqrt(min(_point_segment_d2(p, v[i], v[(i + 1) % len(v)]) for i in range(len(v))))


def point_blocked(zone: Zone, p: Array) -> bool:
    """Whether the point is forbidden by ``zone`` (its margin included; the boundary of the
    forbidden set itself is allowed)."""
    if zone.is_circle:
        assert zone.centre is not None
        d = math.dist((float(p[0]), float(p[1])), zone.centre)
        return d > zone.radius - zone.margin if zone.inclusion else d < zone.radius + zone.margin
    v = np.asarray(zone.vertices, dtype=float)
    inside = inside_polygon(p, v)
    near = zone.margin > 0 and boundary_distance(p, v) < zone.margin
    return (not inside or near) if zone.inclusion else (inside or near)


def segment_blocked(zone: Zone, a: Array, b: Array) -> bool:
    """Whether the straight leg a→b enters what ``zone`` forbids, anywhere along it (not only at
    its ends). With a margin the test is exact: the leg is blocked when an end is on the wrong side
    or it comes closer than the margin to any edge. Without one, a leg is blocked when it crosses
    an edge, or an end or its middle is on the wrong side (a leg that enters and leaves through
    vertices exactly is missed: it has measure zero)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if zone.is_circle:
        assert zone.centre is not None
        c = np.asarray(zone.centre, dtype=float)
        if zone.inclusion:        # a disc is convex: both ends inside keeps the whole leg inside
            limit = zone.radius - zone.margin
            return bool(np.hypot(*(a - c)) > limit or np.hypot(*(b - c)) > limit)
        return _point_segment_d2(c, a, b) < (zone.radius + zone.margin) ** 2
    if not zone.inclusion:
        x0, x1, y0, y1 = zone.box
        if max(a[0], b[0]) <= x0 or min(a[0], b[0]) >= x1 or max(a[1], b[1]) <= y0 or min(a[1], b[1]) >= y1:
            return False                 # the leg's box misses the zone's (grown) box
    v = np.asarray(zone.vertices, dtype=float)
    m = len(v)
    wrong = (lambda p: not inside_polygon(p, v)) if zone.inclusion else (lambda p: inside_polygon(p, v))
    if wrong(a) or wrong(b):
        return True
    m2 = zone.margin * zone.margin
    for i in range(m):
        c, d = v[i], v[(i + 1) % m]
        if zone.margin > 0:
            if segment_segment_d2(a, b, c, d) < m2:
                return True
        elif _proper_crossing(a, b, c, d):
            return True
    return zone.margin <= 0 and wrong((a + b) / 2)


def penetration(zone: Zone, p: Array) -> float:
    """How deep ``p`` lies in what ``zone`` forbids (0 outside it): the objective's graded penalty
    for infeasible paths."""
    if zone.is_circle:
        assert zone.centre is not None
        d = math.dist((float(p[0]), float(p[1])), zone.centre)
        return max(0.0, d - (zone.radius - zone.margin)) if zone.inclusion else \
            max(0.0, zone.radius + zone.margin - d)
    v = np.asarray(zone.vertices, dtype=float)
    dist = boundary_distance(p, v)
    inside = inside_polygon(p, v)
    if zone.inclusion:
        return zone.margin + dist if not inside else max(0.0, zone.margin - dist)
    return zone.margin + dist if inside else max(0.0, zone.margin - dist)


def route_blocked_by(zones: Sequence[Zone], route: Array) -> Zone | None:
    """The first zone a polyline (k >= 1 points) enters, checked leg by leg; None if it is clear."""
    route = np.atleast_2d(np.asarray(route, dtype=float))
    for zone in zones:
        if len(route) == 1:
            if point_blocked(zone, route[0]):
                return zone
            continue
        if any(segment_blocked(zone, route[i], route[i + 1]) for i in range(len(route) - 1)):
            return zone
    return None


# --- the kernels' table ----------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ZoneTable:
    """The polygon zones and operating areas as flat arrays, in any 2-D frame (the objective's is
    the line frame): zone ``z`` has kind ``kind[z]``, vertices ``vx/vy[ptr[z]:ptr[z+1]]`` (exclusion
    polygons counter-clockwise, operating areas clockwise: their outside is the obstacle; a circle:
    its centre, radius ``radius[z]``), margin ``margin[z]`` and a bounding box
    ``box[z] = (x0, x1, y0, y1)`` grown by the margin. Exclusion circles are not in it: they are
    planned as threats."""

    kind: NDArray[np.int64]
    ptr: NDArray[np.int64]
    vx: Array
    vy: Array
    margin: Array
    radius: Array
    box: Array

    @classmethod
    def of(cls, zones: Sequence[Zone]) -> ZoneTable:
        planned = planned_zones(zones)
        sizes = np.array([1 if z.is_circle else len(z.vertices) for z in planned], dtype=np.int64)
        ptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        v = np.array([p for z in planned for p in ((z.centre,) if z.is_circle else z.vertices)],
                     dtype=float).reshape(-1, 2)
        circle = np.array([z.is_circle for z in planned], dtype=bool)
        inclusion = np.array([z.inclusion for z in planned], dtype=bool)
        kind = np.where(circle, INCLUSION_CIRCLE, np.where(inclusion, INCLUSION_POLYGON, EXCLUSION_POLYGON))
        if len(planned):
            # orientation by the shoelace sum of each polygon; reverse those the wrong way round
            owner = np.repeat(np.arange(len(planned)), sizes)
            nxt = np.arange(len(v)) + 1
            nxt[ptr[1:] - 1] = ptr[:-1]
            area2 = np.bincount(owner, weights=v[:, 0] * v[nxt, 1] - v[nxt, 0] * v[:, 1], minlength=len(planned))
            flip = ~circle & ((area2 > 0) == inclusion)
            idx = np.arange(len(v))
            local = idx - ptr[owner]
            idx = np.where(flip[owner], ptr[owner + 1] - 1 - local, idx)
            v = v[idx]
        return cls._built(kind.astype(np.int64), ptr, v[:, 0].copy(), v[:, 1].copy(),
                          np.array([z.margin for z in planned], dtype=float),
                          np.array([z.radius for z in planned], dtype=float))

    @classmethod
    def _built(cls, kind: NDArray[np.int64], ptr: NDArray[np.int64], vx: Array, vy: Array, margin: Array,
               radius: Array) -> ZoneTable:
        count = kind.size
        box = np.zeros((count, 4))
        if count:
            starts = ptr[:-1]
            grow = margin + np.where(kind == INCLUSION_CIRCLE, radius, 0.0)
            box = np.column_stack([np.minimum.reduceat(vx, starts) - grow, np.maximum.reduceat(vx, starts) + grow,
                                   np.minimum.reduceat(vy, starts) - grow, np.maximum.reduceat(vy, starts) + grow])
        return cls(kind=kind, ptr=ptr, vx=np.ascontiguousarray(vx), vy=np.ascontiguousarray(vy),
                   margin=np.ascontiguousarray(margin), radius=np.ascontiguousarray(radius), box=box)

    @property
    def count(self) -> int:
        return int(self.kind.size)

    @cached_property
    def packed(self) -> tuple[NDArray[np.int64], Array]:
        """What the compiled kernels take (:mod:`lavlink.plan.zone_kernels`): ``ti`` = [Z, V, kinds,
        vertex pointers] and ``tf`` = [x of the vertices, their y, margins, radii, boxes]."""
        ti = np.concatenate([[self.count, self.vx.size], self.kind, self.ptr]).astype(np.int64)
        tf = np.concatenate([self.vx, self.vy, self.margin, self.radius, self.box.reshape(-1)]).astype(float)
        return ti, tf

    def transformed(self, transform: Callable[[Array], tuple[Array, Array]]) -> ZoneTable:
        """The table in another frame: ``transform`` maps points (N, 2) to (x, y); a rigid motion
        (the line frame), so orientations and margins are kept."""
        x, y = transform(np.column_stack([self.vx, self.vy]))
        return self._built(self.kind, self.ptr, np.asarray(x, dtype=float), np.asarray(y, dtype=float),
                           self.margin, self.radius)

    def zones(self) -> list[Zone]:
        """The table's rows as :class:`Zone`\\ s in its frame (for the reference geometry)."""
        out = []
        for z in range(self.count):
            lo, hi = int(self.ptr[z]), int(self.ptr[z + 1])
            pts = tuple(zip(self.vx[lo:hi].tolist(), self.vy[lo:hi].tolist()))
            inclusion = int(self.kind[z]) != EXCLUSION_POLYGON
            if int(self.kind[z]) == INCLUSION_CIRCLE:
                out.append(Zone(z, inclusion=True, margin=float(self.margin[z]), centre=pts[0],
                                radius=float(self.radius[z])))
            else:
                out.append(Zone(z, pts, inclusion=inclusion, margin=float(self.margin[z])))
        return out

    def grown(self, extra: float | Array) -> ZoneTable:
        """Every margin larger by ``extra`` (the band's prior knowledge: gaps a coded path cannot use)."""
        return self._built(self.kind, self.ptr, self.vx, self.vy, self.margin + extra, self.radius)

    def corner_discs(self) -> Array:
        """The discs a path can wrap round, (K, 9) rows ``(x, y, r, 0, n1x, n1y, n2x, n2y, zone)``: the
        convex corners of exclusion polygons and the reflex corners of operating areas (convex in
        the stored clockwise order), radius the zone's margin, with the cone of outward normals
        (counter-clockwise from n1 to n2) their tangents must lie in."""
        poly = np.nonzero(self.kind != INCLUSION_CIRCLE)[0]
        if poly.size == 0:
            return np.zeros((0, 9))
        lo, hi = self.ptr[poly], self.ptr[poly + 1]
        idx = np.concatenate([np.arange(a, b) for a, b in zip(lo, hi)])
        owner = np.repeat(poly, hi - lo)
        first, last = self.ptr[owner], self.ptr[owner + 1] - 1
        prev = np.where(idx == first, last, idx - 1)
        nxt = np.where(idx == last, first, idx + 1)
        vx, vy = self.vx, self.vy
        e1 = np.column_stack([vx[idx] - vx[prev], vy[idx] - vy[prev]])
        e2 = np.column_stack([vx[nxt] - vx[idx], vy[nxt] - vy[idx]])
        turn = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        n1 = np.column_stack([e1[:, 1], -e1[:, 0]]) / np.hypot(e1[:, 0], e1[:, 1])[:, None]
        n2 = np.column_stack([e2[:, 1], -e2[:, 0]]) / np.hypot(e2[:, 0], e2[:, 1])[:, None]
        ok = turn > 0
        return np.ascontiguousarray(np.column_stack([vx[idx], vy[idx], self.margin[owner], np.zeros(idx.size), n1,
                                                     n2, owner])[ok])


def zone_table(zones: Sequence[Zone]) -> ZoneTable:
    """:meth:`ZoneTable.of`."""
    return ZoneTable.of(zones)


def planned_zones(zones: Sequence[Zone]) -> tuple[Zone, ...]:
    """The zones the polygon machinery plans with (exclusion circles go to the threats)."""
    return tuple(z for z in zones if not (z.is_circle and not z.inclusion))


def circle_threats(zones: Sequence[Zone], first_id: int) -> list[tuple[int, Point, float]]:
    """(id, centre, radius + margin) of the exclusion circles, which are planned as threats."""
    out = []
    for i, z in enumerate(z for z in zones if z.is_circle and not z.inclusion):
        assert z.centre is not None
        out.append((first_id + i, z.centre, z.radius + z.margin))
    return out
