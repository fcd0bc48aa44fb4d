"""Compiled (numba) kernels for zones: leg checks and the objective's and dp's zone parts.

The threat kernels (:mod:`lavlink.plan.kernels`) are not touched by zones: a world without zones
runs exactly the code it ran before. The certificate's search round zones is
:mod:`lavlink.plan.zone_search` (it calls the leg checks here).

Zones come packed in two flat arrays (:meth:`lavlink.plan.zones.ZoneTable.packed`), ``ti``
(int64: the zone count Z, the vertex count V, then each zone's kind and its vertex pointers) and
``tf`` (float64: the vertices' x, their y, then each zone's margin, radius and box); the segments'
index of :mod:`lavlink.plan.zone_strips` likewise in ``si``/``sf``. Two arrays, not seven: every
array passed to a compiled call that is not inlined costs its reference counts (about 10 ns each,
measured), and these calls run for every segment of every path. The geometry follows
:mod:`lavlink.plan.zones` (the oracle) operation by operation; ``tol`` makes a test permissive by
that much (the certificate's graph, whose tangent points lie exactly on the margin).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

S0, S1, S2, S3, S4 = 0.1, 0.3, 0.5, 0.7, 0.9     # SPEC §2's quadrature fractions, as the threats'
EXCLUSION_POLYGON, INCLUSION_POLYGON, INCLUSION_CIRCLE = 0, 1, 2
#: header of the segments' index ``si``: counts (segments, no-fly pairs, area pairs), then offsets
SI_S, SI_P, SI_A, SI_PPTR, SI_PZONE, SI_PEPTR, SI_PEDGES, SI_NXT, SI_APTR, SI_AZONE, SI_AEPTR, SI_AEDGES = range(12)
SI_HEADER = 12


# --- the packed table ------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def _span(ti: np.ndarray, z: int) -> tuple[int, int]:
    """Zone z's vertex indices [lo, hi)."""
    return ti[2 + ti[0] + z], ti[3 + ti[0] + z]


@njit(cache=True, inline="always")
def _margin(ti: np.ndarray, tf: np.ndarray, z: int) -> float:
    return tf[2 * ti[1] + z]


@njit(cache=True, inline="always")
def _radius(ti: np.ndarray, tf: np.ndarray, z: int) -> float:
    return tf[2 * ti[1] + ti[0] + z]


@njit(cache=True, inline="always")
def _box(ti: np.ndarray, tf: np.ndarray, z: int, c: int) -> float:
    return tf[2 * ti[1] + 2 * ti[0] + 4 * z + c]


# --- geometry --------------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def _ps_d2(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Squared distance from point p to segment ab."""
    dx, dy = bx - ax, by - ay
    t = ((px - ax) * dx + (py - ay) * dy) / max(dx * dx + dy * dy, 1e-300)
    t = min(max(t, 0.0), 1.0)
    ex, ey = ax + t * dx - px, ay + t * dy - py
    return ex * ex + ey * ey


@njit(cache=True, inline="always")
def _orient(ox: float, oy: float, ax: float, ay: float, bx: float, by: float) -> float:
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@njit(cache=True, inline="always")
def _proper(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float) -> bool:
    d1 = _orient(cx, cy, dx, dy, ax, ay)
    d2 = _orient(cx, cy, dx, dy, bx, by)
    d3 = _orient(ax, ay, bx, by, cx, cy)
    d4 = _orient(ax, ay, bx, by, dx, dy)
    return ((d1 > 0 and d2 < 0) or (d1 < 0 and d2 > 0)) and ((d3 > 0 and d4 < 0) or (d3 < 0 and d4 > 0))


@njit(cache=True, inline="always")
def _ss_d2(ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float) -> float:
    if _proper(ax, ay, bx, by, cx, cy, dx, dy):
        return 0.0
    return min(min(_ps_d2(ax, ay, cx, cy, dx, dy), _ps_d2(bx, by, cx, cy, dx, dy)),
               min(_ps_d2(cx, cy, ax, ay, bx, by), _ps_d2(dx, dy, ax, ay, bx, by)))


@njit(cache=True)
def _inside(px: float, py: float, tf: np.ndarray, nv: int, lo: int, hi: int) -> bool:
    """Crossing number of a horizontal ray (vertex j at tf[j], tf[nv + j])."""
    inside = False
    j = hi - 1
    for i in range(lo, hi):
        yi, yj = tf[nv + i], tf[nv + j]
        if (yi > py) != (yj > py) and px < (tf[j] - tf[i]) * (py - yi) / (yj - yi) + tf[i]:
            inside = not inside
        j = i
    return inside


@njit(cache=True)
def _boundary_d2(px: float, py: float, tf: np.ndarray, nv: int, lo: int, hi: int) -> float:
    best = np.inf
    j = hi - 1
    for i in range(lo, hi):
        best = min(best, _ps_d2(px, py, tf[j], tf[nv + j], tf[i], tf[nv + i]))
        j = i
    return best


@njit(cache=True)
def _signed(px: float, py: float, z: int, ti: np.ndarray, tf: np.ndarray) -> float:
    """Signed distance to the allowed side's edge: > 0 on the allowed side (outside an exclusion
    polygon, inside an operating area), < 0 on the forbidden side."""
    lo, hi = _span(ti, z)
    nv = ti[1]
    kind = ti[2 + z]
    if kind == INCLUSION_CIRCLE:
        return _radius(ti, tf, z) - math.hypot(px - tf[lo], py - tf[nv + lo])
    d = math.sqrt(_boundary_d2(px, py, tf, nv, lo, hi))
    inside = _inside(px, py, tf, nv, lo, hi)
    if kind == INCLUSION_POLYGON:
        return d if inside else -d
    return -d if inside else d


@njit(cache=True)
def point_blocked(px: float, py: float, z: int, ti: np.ndarray, tf: np.ndarray, tol: float) -> bool:
    if ti[2 + z] == EXCLUSION_POLYGON and (px < _box(ti, tf, z, 0) or px > _box(ti, tf, z, 1)
                                          or py < _box(ti, tf, z, 2) or py > _box(ti, tf, z, 3)):
        return False
    return _signed(px, py, z, ti, tf) < _margin(ti, tf, z) - tol


@njit(cache=True)
def segment_blocked(ax: float, ay: float, bx: float, by: float, z: int, ti: np.ndarray, tf: np.ndarray,
                    tol: float) -> bool:
    """Does the leg a→b enter what zone ``z`` forbids (see :func:`lavlink.plan.zones.segment_blocked`)?"""
    k = ti[2 + z]
    lo, hi = _span(ti, z)
    nv = ti[1]
    margin = _margin(ti, tf, z)
    m = margin - tol
    if k == INCLUSION_CIRCLE:
        limit = _radius(ti, tf, z) - margin + tol
        cx, cy = tf[lo], tf[nv + lo]
        return (ax - cx) ** 2 + (ay - cy) ** 2 > limit * limit or (bx - cx) ** 2 + (by - cy) ** 2 > limit * limit
    if k == EXCLUSION_POLYGON:
        x0, x1, y0, y1 = _box(ti, tf, z, 0), _box(ti, tf, z, 1), _box(ti, tf, z, 2), _box(ti, tf, z, 3)
        if max(ax, bx) <= x0 or min(ax, bx) >= x1 or max(ay, by) <= y0 or min(ay, by) >= y1:
            return False
        # the circle round the grown box: a cheap test for long slanted legs, whose boxes overlap much
        hx, hy = 0.5 * (x1 - x0), 0.5 * (y1 - y0)
        if _ps_d2(x0 + hx, y0 + hy, ax, ay, bx, by) >= hx * hx + hy * hy:
            return False
    if m > 0:
        wrong = _inside(ax, ay, tf, nv, lo, hi)
        if k == INCLUSION_POLYGON:
            wrong = not wrong
        if wrong:
            return True
        m2 = m * m
        sx0, sx1, sy0, sy1 = min(ax, bx) - m, max(ax, bx) + m, min(ay, by) - m, max(ay, by) + m
        j = hi - 1
        for i in range(lo, hi):
            xi, xj, yi, yj = tf[i], tf[j], tf[nv + i], tf[nv + j]
            # an edge whose box is farther than the margin from the leg's box cannot come closer
            if not (max(xi, xj) <= sx0 or min(xi, xj) >= sx1 or max(yi, yj) <= sy0 or min(yi, yj) >= sy1) \
                    and _ss_d2(ax, ay, bx, by, xj, yj, xi, yi) < m2:
                return True
            j = i
        return False
    # no margin: a crossing, or an end or the middle on the wrong side
    if _signed(ax, ay, z, ti, tf) < m or _signed(bx, by, z, ti, tf) < m:
        return True
    j = hi - 1
    for i in range(lo, hi):
        if _proper(ax, ay, bx, by, tf[j], tf[nv + j], tf[i], tf[nv + i]):
            return True
        j = i
    return _signed(0.5 * (ax + bx), 0.5 * (ay + by), z, ti, tf) < m


@njit(cache=True)
def _zone_cost(ax: float, ay: float, dx: float, dy: float, seg: float, z: int, ti: np.ndarray,
               tf: np.ndarray) -> float:
    """The penalty of a blocked leg: its length times (1 + the mean depth of the five samples in
    units of the leg's along-track length): infeasible paths that intrude less rank better."""
    acc = 0.0
    m = _margin(ti, tf, z)
    for s in (S0, S1, S2, S3, S4):
        acc += max(0.0, m - _signed(ax + s * dx, ay + s * dy, z, ti, tf))
    return seg * (1.0 + acc / (5.0 * max(abs(dx), 1e-300)))


# --- the objective and dp ------------------------------------------------------------------------

@njit(cache=True)
def _strip_blocked(ax: float, ay: float, bx: float, by: float, z: int, e_lo: int, e_hi: int, o_edges: int,
                   si: np.ndarray, ti: np.ndarray, tf: np.ndarray, exclusion: bool) -> bool:
    """:func:`segment_blocked` for a coded segment, knowing the edges of zone ``z`` over its strip
    (``si[o_edges + e_lo : o_edges + e_hi]``, each from vertex j to its next): only they can come
    within the margin, and a vertical ray through a (on the strip's edge) crosses only them."""
    m = _margin(ti, tf, z)
    if ti[2 + z] == INCLUSION_CIRCLE or m <= 0:
        return segment_blocked(ax, ay, bx, by, z, ti, tf, 0.0)
    nv = ti[1]
    o_nxt = si[SI_NXT]
    inside = False
    for q in range(e_lo, e_hi):
        j = si[o_edges + q]
        i = si[o_nxt + j]
        xj, xi = tf[j], tf[i]
        if (xj <= ax) != (xi <= ax) and tf[nv + j] + (ax - xj) * (tf[nv + i] - tf[nv + j]) / (xi - xj) > ay:
            inside = not inside
    if inside == exclusion:
        return True
    m2 = m * m
    sx0, sx1, sy0, sy1 = min(ax, bx) - m, max(ax, bx) + m, min(ay, by) - m, max(ay, by) + m
    for q in range(e_lo, e_hi):
        j = si[o_edges + q]
        i = si[o_nxt + j]
        xi, xj, yi, yj = tf[i], tf[j], tf[nv + i], tf[nv + j]
        if not (max(xi, xj) <= sx0 or min(xi, xj) >= sx1 or max(yi, yj) <= sy0 or min(yi, yj) >= sy1) \
                and _ss_d2(ax, ay, bx, by, xj, yj, xi, yi) < m2:
            return True
    return False


@njit(cache=True)
def _segment_zones(xa: float, ya: float, dx: float, yb: float, i: int, si: np.ndarray, sf: np.ndarray,
                   ti: np.ndarray, tf: np.ndarray, first_only: bool) -> tuple[bool, float]:
    """(blocked, penalty) of coded segment i from (xa, ya) to (xa + dx, yb), by the segments' index
    of :func:`lavlink.plan.zone_strips.segment_index`. ``first_only``: stop at the first block."""
    n_s, n_p, n_a = si[SI_S], si[SI_P], si[SI_A]
    o_pptr, o_pzone, o_peptr, o_aptr = si[SI_PPTR], si[SI_PZONE], si[SI_PEPTR], si[SI_APTR]
    o_phi, o_tall, o_alo, o_ahi = n_p, 2 * n_p, 2 * n_p + n_s, 2 * n_p + n_s + n_a
    y_min, y_max = min(ya, yb), max(ya, yb)
    blocked = False
    cost = 0.0
    dy = yb - ya
    seg = math.sqrt(dx * dx + dy * dy)
    lo, hi = si[o_pptr + i], si[o_pptr + i + 1]
    end = hi
    key = y_min - sf[o_tall + i]
    while lo < hi:                      # the first pair whose ordinates could reach y_min
        mid = (lo + hi) // 2
        if sf[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    q = lo
    while q < end and sf[q] < y_max:    # pairs starting above the segment cannot meet it
        z = si[o_pzone + q]
        if sf[o_phi + q] > y_min and _strip_blocked(xa, ya, xa + dx, yb, z, si[o_peptr + q], si[o_peptr + q + 1],
                                                   si[SI_PEDGES], si, ti, tf, True):
            if first_only:
                return True, np.inf
            blocked = True
            cost += _zone_cost(xa, ya, dx, dy, seg, z, ti, tf)
        q += 1
    for q in range(si[o_aptr + i], si[o_aptr + i + 1]):
        if sf[o_alo + q] <= y_min and y_max <= sf[o_ahi + q]:
            continue                    # inside the strip's safe rectangle of the operating area
        z = si[si[SI_AZONE] + q]
        if _strip_blocked(xa, ya, xa + dx, yb, z, si[si[SI_AEPTR] + q], si[si[SI_AEPTR] + q + 1], si[SI_AEDGES],
                          si, ti, tf, False):
            if first_only:
                return True, np.inf
            blocked = True
            cost += _zone_cost(xa, ya, dx, dy, seg, z, ti, tf)
    return blocked, cost


@njit(cache=True)
def path_zones(y: np.ndarray, xs: np.ndarray, si: np.ndarray, sf: np.ndarray, ti: np.ndarray, tf: np.ndarray,
               zone_cost: np.ndarray, infeasible: np.ndarray) -> None:
    """The zone parts of a (P, n) population: ``zone_cost`` (P,) written, ``infeasible`` or-ed."""
    p_count, n = y.shape
    for p in range(p_count):
        total = 0.0
        bad = False
        ya = 0.0
        for i in range(n + 1):
            yb = y[p, i] if i < n else 0.0
            blocked, cost = _segment_zones(xs[i], ya, xs[i + 1] - xs[i], yb, i, si, sf, ti, tf, False)
            if blocked:
                bad = True
                total += cost
            ya = yb
        zone_cost[p] = total
        if bad:
            infeasible[p] = True


@njit(cache=True)
def zone_layers(grids: np.ndarray, xs: np.ndarray, si: np.ndarray, sf: np.ndarray, ti: np.ndarray,
                tf: np.ndarray, k: float, feasible_only: bool) -> np.ndarray:
    """What zones add to each of dp's layer costs, (n+1, G, G): +inf for a blocked segment with
    ``feasible_only``, else k × its penalty. Layer 0 uses row 0 (from the start), layer n column 0
    (to the target)."""
    n, g = grids.shape
    out = np.zeros((n + 1, g, g))
    o_pptr, o_aptr = si[SI_PPTR], si[SI_APTR]
    for i in range(n + 1):
        if si[o_pptr + i + 1] == si[o_pptr + i] and si[o_aptr + i + 1] == si[o_aptr + i]:
            continue
        xa = xs[i]
        dx = xs[i + 1] - xa
        na = 1 if i == 0 else g
        nb = 1 if i == n else g
        for a in range(na):
            ya = 0.0 if i == 0 else grids[i - 1, a]
            for b in range(nb):
                yb = 0.0 if i == n else grids[i, b]
                blocked, cost = _segment_zones(xa, ya, dx, yb, i, si, sf, ti, tf, feasible_only)
                if blocked:
                    out[i, a, b] = np.inf if feasible_only else k * cost
    return out
