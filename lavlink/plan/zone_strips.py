"""The zones as the coded path's segments see them: what the objective's and dp's kernels test.

A coded path's segment i always runs between the fixed abscissae ``x_i`` and ``x_{i+1}`` (the line
frame), whatever its ordinates. So, once per objective, every zone is cut into the **strips**
``[x_i - m, x_{i+1} + m]`` (m its margin): only the edges that cross a strip can come within the
margin of a segment in it, and only they decide (by a vertical ray) whether a point of it lies
inside the polygon. For each (segment, no-fly zone) pair the ordinates the zone can reach in the
strip are known too, so a segment wholly above or below them is clear without a test; the pairs of
a segment are sorted by their lowest ordinate (a binary search skips those below a segment). For an
operating area the strip's **safe** ordinates are known: a segment with both ends there is clear
(the strip rectangle is convex and the area's edges keep the margin away from it).

:func:`segment_index` returns the tuple :func:`lavlink.plan.zone_kernels.path_zones` and
:func:`lavlink.plan.zone_kernels.zone_layers` take.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lavlink.plan.geometry import Array
from lavlink.plan.zone_kernels import SI_HEADER, _inside
from lavlink.plan.zones import EXCLUSION_POLYGON, INCLUSION_CIRCLE, ZoneTable

Index = tuple[NDArray[np.int64], ...]


def _strip_edges(table: ZoneTable, xs: Array) -> tuple[NDArray[np.intp], NDArray[np.intp], Array, Array]:
    """Every (segment, edge) whose edge reaches the segment's strip, with the ordinates of the edge's
    part over the strip grown by the margin: (segment, edge start vertex, lowest, highest)."""
    poly = np.nonzero(table.kind != INCLUSION_CIRCLE)[0]
    if poly.size == 0:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty, np.zeros(0), np.zeros(0)
    starts = np.concatenate([np.arange(table.ptr[z], table.ptr[z + 1]) for z in poly])
    owner = np.searchsorted(table.ptr, starts, side="right") - 1
    nxt = np.where(starts == table.ptr[owner + 1] - 1, table.ptr[owner], starts + 1)
    x0, y0, x1, y1 = table.vx[starts], table.vy[starts], table.vx[nxt], table.vy[nxt]
    m = table.margin[owner]
    a = xs[:-1, None] - m[None, :]
    b = xs[1:, None] + m[None, :]
    seg, col = np.nonzero((np.maximum(x0, x1)[None, :] > a) & (np.minimum(x0, x1)[None, :] < b))
    dx = (x1 - x0)[col]
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = np.where(dx != 0, (a[seg, col] - x0[col]) / dx, -np.inf)
        t1 = np.where(dx != 0, (b[seg, col] - x0[col]) / dx, np.inf)
    lo_t = np.clip(np.minimum(t0, t1), 0.0, 1.0)
    hi_t = np.clip(np.maximum(t0, t1), 0.0, 1.0)
    ya = y0[col] + lo_t * (y1 - y0)[col]
    yb = y0[col] + hi_t * (y1 - y0)[col]
    return seg, starts[col], np.minimum(ya, yb) - m[col], np.maximum(ya, yb) + m[col]


def next_vertices(table: ZoneTable) -> NDArray[np.int64]:
    """For every vertex index, the index of the next vertex of its polygon (the edge's end)."""
    idx = np.arange(table.vx.size)
    owner = np.searchsorted(table.ptr, idx, side="right") - 1
    return np.where(idx == table.ptr[owner + 1] - 1, table.ptr[owner], idx + 1).astype(np.int64)


def segment_index(table: ZoneTable, xs: Array) -> tuple[NDArray[np.int64], Array]:
    """The kernels' view of ``table`` for segments between the abscissae ``xs`` (start and target
    included), packed: ``si`` = the header of :mod:`lavlink.plan.zone_kernels` (segments, no-fly
    pairs, area pairs, offsets), then pair ptr per segment, pair zone, pair edge ptr, pair edges,
    next vertex, area ptr per segment, area zone, area edge ptr, area edges; ``sf`` = the pairs'
    lowest and highest ordinates, the tallest pair of each segment, the areas' safe lowest and
    highest ordinates."""
    n_seg = xs.size - 1
    seg, edge, lo, hi = _strip_edges(table, xs)
    owner = (np.searchsorted(table.ptr, edge, side="right") - 1).astype(np.int64)
    exclusion = table.kind[owner] == EXCLUSION_POLYGON
    out: list[NDArray] = []
    for chosen in (exclusion, ~exclusion):
        s, e, z, a, b = seg[chosen], edge[chosen], owner[chosen], lo[chosen], hi[chosen]
        order = np.lexsort((z, s))
        s, e, z, a, b = s[order], e[order], z[order], a[order], b[order]
        first = np.r_[True, (s[1:] != s[:-1]) | (z[1:] != z[:-1])] if s.size else np.zeros(0, dtype=bool)
        starts = np.nonzero(first)[0]
        p_seg, p_zone = s[starts], z[starts]
        p_lo = np.minimum.reduceat(a, starts) if starts.size else np.zeros(0)
        p_hi = np.maximum.reduceat(b, starts) if starts.size else np.zeros(0)
        p_eptr = np.r_[starts, s.size].astype(np.int64)
        out.append((p_seg, p_zone, p_lo, p_hi, p_eptr, e.astype(np.int64)))  # type: ignore[arg-type]
    # no-fly pairs: sorted by their lowest ordinate within each segment
    p_seg, p_zone, p_lo, p_hi, p_eptr, p_edges = out[0]  # type: ignore[misc]
    order = np.lexsort((p_lo, p_seg))
    sizes = np.diff(p_eptr)[order]
    eptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    # each pair's edges, in the new order: its old first edge plus 0, 1, ...
    edges = (np.repeat(p_eptr[:-1][order], sizes) + np.arange(int(sizes.sum())) - np.repeat(eptr[:-1], sizes)
             ).astype(np.int64)
    p_seg, p_zone, p_lo, p_hi = p_seg[order], p_zone[order], p_lo[order], p_hi[order]
    ptr = np.concatenate([[0], np.cumsum(np.bincount(p_seg, minlength=n_seg))]).astype(np.int64)
    tallest = np.zeros(n_seg)
    np.maximum.at(tallest, p_seg, p_hi - p_lo)
    a_ptr, a_zone, a_eptr, a_edges, a_lo, a_hi = _area_index(table, xs, out[1])  # type: ignore[arg-type]
    ints = [ptr, p_zone.astype(np.int64), eptr, p_edges[edges] if edges.size else edges, next_vertices(table),
            a_ptr, a_zone, a_eptr, a_edges]
    offsets = np.cumsum([SI_HEADER] + [len(x) for x in ints[:-1]])
    header = [n_seg, p_zone.size, a_zone.size, *offsets]
    si = np.concatenate([np.array(header, dtype=np.int64), *[np.asarray(x, dtype=np.int64) for x in ints]])
    sf = np.concatenate([p_lo, p_hi, tallest, a_lo, a_hi]).astype(float)
    return si, sf


def _area_index(table: ZoneTable, xs: Array, pairs: tuple[NDArray, ...]) -> Index:
    """Every operating area for every segment: (ptr per segment, zone, edge ptr, edges, safe lowest,
    safe highest); an area with no edge over a strip has an empty edge list (its strip is outside)."""
    n_seg = xs.size - 1
    areas = np.nonzero(table.kind != EXCLUSION_POLYGON)[0]
    p_seg, p_zone, _, _, p_eptr, p_edges = pairs
    found = {(int(i), int(z)): q for q, (i, z) in enumerate(zip(p_seg, p_zone))}
    zone_out, eptr, edges, safe_lo, safe_hi = [], [0], [], [], []
    nxt = next_vertices(table)
    for i in range(n_seg):
        for z in areas:
            q = found.get((i, int(z)))
            mine = p_edges[p_eptr[q]:p_eptr[q + 1]] if q is not None else np.zeros(0, dtype=np.int64)
            zone_out.append(z)
            edges.append(mine)
            eptr.append(eptr[-1] + mine.size)
            lo, hi = _safe(table, int(z), xs[i], xs[i + 1], mine, nxt)
            safe_lo.append(lo)
            safe_hi.append(hi)
    ptr = (np.arange(n_seg + 1) * areas.size).astype(np.int64)
    return (ptr, np.array(zone_out, dtype=np.int64), np.array(eptr, dtype=np.int64),
            np.concatenate(edges).astype(np.int64) if edges else np.zeros(0, dtype=np.int64),
            np.array(safe_lo, dtype=float), np.array(safe_hi, dtype=float))


def _safe(table: ZoneTable, z: int, xa: float, xb: float, edges: NDArray[np.int64], nxt: NDArray[np.int64]
          ) -> tuple[float, float]:
    """Ordinates (lo, hi) where the strip [xa, xb] lies inside operating area ``z`` at least its
    margin from its edges ((inf, -inf): none known). The largest gap between the edges' ordinates
    over the strip (grown by the margin) whose middle is inside."""
    m = float(table.margin[z])
    lo_v, hi_v = int(table.ptr[z]), int(table.ptr[z + 1])
    tf = table.packed[1]
    vx, vy = table.vx[lo_v:hi_v], table.vy[lo_v:hi_v]
    if int(table.kind[z]) == INCLUSION_CIRCLE:
        r = float(table.radius[z]) - m
        far = max(abs(xa - vx[0]), abs(xb - vx[0]))
        if far >= r:
            return np.inf, -np.inf
        half = float(np.sqrt(r * r - far * far))
        return float(vy[0]) - half, float(vy[0]) + half
    cuts = []
    ends = nxt[edges]
    for x0, y0, x1, y1 in zip(table.vx[edges].tolist(), table.vy[edges].tolist(), table.vx[ends].tolist(),
                              table.vy[ends].tolist()):
        a, b = xa - m, xb + m
        t0, t1 = (0.0, 1.0) if x1 == x0 else sorted(((a - x0) / (x1 - x0), (b - x0) / (x1 - x0)))
        t0, t1 = min(max(t0, 0.0), 1.0), min(max(t1, 0.0), 1.0)
        ya, yb = y0 + t0 * (y1 - y0), y0 + t1 * (y1 - y0)
        cuts.append((min(ya, yb) - m, max(ya, yb) + m))
    best: tuple[float, float] = (np.inf, -np.inf)
    top = -np.inf
    for a, b in sorted(cuts) + [(np.inf, np.inf)]:
        if np.isfinite(top) and a > top and np.isfinite(a) and a - top > best[1] - best[0] and \
                _inside((xa + xb) / 2, (top + a) / 2, tf, table.vx.size, lo_v, hi_v):
            best = (float(top), float(a))
        top = max(top, b)
    return best
