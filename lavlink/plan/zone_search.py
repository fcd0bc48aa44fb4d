"""The certificate's search round zones, compiled (numba): A* over the tangent visibility graph of
threat circles and the discs round polygon corners (:mod:`lavlink.plan.zone_graph` says what the
graph is and why it is exact).

Its kernels call the leg checks of :mod:`lavlink.plan.zone_kernels`. numba's on-disk cache does not
see a change in a function another file's kernel calls, so this module drops its own cache files
when ``zone_kernels.py`` is newer than them (:func:`_drop_stale_cache`, at import).

Arrays, not tuples of them, travel between the kernels here: a tuple passed on every call costs
the reference counts of every array in it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit

from lavlink.plan import zone_kernels
from lavlink.plan.zone_kernels import EXCLUSION_POLYGON, _box, _margin, _ps_d2, _signed, point_blocked, segment_blocked


def _drop_stale_cache() -> None:
    """Remove this module's numba cache files older than ``zone_kernels.py`` (whose functions these
    kernels compile in): they would otherwise be loaded with the old leg checks in them."""
    here = Path(__file__)
    dependency = Path(zone_kernels.__file__).stat().st_mtime
    folder = here.parent / "__pycache__"
    try:
        stale = [f for f in folder.glob(f"{here.stem}.*.nb[ic]") if f.stat().st_mtime < dependency]
        for f in stale:
            f.unlink()
    except OSError:          # a read-only install: its caches were made after its files
        pass


_drop_stale_cache()


@njit(cache=True)
def _grow(a: np.ndarray, size: int) -> np.ndarray:
    if size <= a.shape[0]:
        return a
    b = np.empty((max(size, 2 * a.shape[0]),) + a.shape[1:], dtype=a.dtype)
    b[:a.shape[0]] = a
    return b


@njit(cache=True)
def _make_grid(ext: np.ndarray, tc: np.ndarray, ti: np.ndarray, tf: np.ndarray
               ) -> tuple[np.ndarray, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The obstacles overlapping each cell of a grid over ``ext`` (x0, x1, y0, y1): threat t as id t,
    exclusion zone z as T + z, in CSR form; obstacles outside ``ext`` are left out (nothing the
    search considers lies there). Operating areas are listed apart: they are tested everywhere.
    Returns (lo_x, lo_y, cell), side, cell starts, obstacle ids, stamps (the last: the query count),
    operating areas."""
    kind = ti[2:2 + ti[0]]
    t_count = tc.shape[0]
    total = t_count + kind.size
    span = max(ext[1] - ext[0], ext[3] - ext[2], 1e-9)
    side = min(max(int(2.0 * math.sqrt(total)), 1), 96)
    cell = span / side * (1.0 + 1e-9)
    lo_x, lo_y = ext[0], ext[2]
    cells = np.full((total, 4), -1, dtype=np.int64)
    incl = np.empty(kind.size, dtype=np.int64)
    n_incl = 0
    for o in range(total):
        if o < t_count:
            x0, x1, y0, y1 = tc[o, 0] - tc[o, 2], tc[o, 0] + tc[o, 2], tc[o, 1] - tc[o, 2], tc[o, 1] + tc[o, 2]
        else:
            z = o - t_count
            if kind[z] != EXCLUSION_POLYGON:
                incl[n_incl] = o
                n_incl += 1
                continue
            x0, x1, y0, y1 = _box(ti, tf, z, 0), _box(ti, tf, z, 1), _box(ti, tf, z, 2), _box(ti, tf, z, 3)
        if x1 < ext[0] or x0 > ext[1] or y1 < ext[2] or y0 > ext[3]:
            continue
        cells[o, 0] = min(max(int((x0 - lo_x) / cell), 0), side - 1)
        cells[o, 1] = min(max(int((x1 - lo_x) / cell), 0), side - 1)
        cells[o, 2] = min(max(int((y0 - lo_y) / cell), 0), side - 1)
        cells[o, 3] = min(max(int((y1 - lo_y) / cell), 0), side - 1)
    start = np.zeros(side * side + 1, dtype=np.int64)
    for o in range(total):
        if cells[o, 0] >= 0:
            for cx in range(cells[o, 0], cells[o, 1] + 1):
                for cy in range(cells[o, 2], cells[o, 3] + 1):
                    start[cx * side + cy + 1] += 1
    for c in range(side * side):
        start[c + 1] += start[c]
    ids = np.empty(start[-1], dtype=np.int64)
    fill = start[:-1].copy()
    for o in range(total):
        if cells[o, 0] >= 0:
            for cx in range(cells[o, 0], cells[o, 1] + 1):
                for cy in range(cells[o, 2], cells[o, 3] + 1):
                    ids[fill[cx * side + cy]] = o
                    fill[cx * side + cy] += 1
    stamp = np.zeros(total + 1, dtype=np.int64)
    return np.array([lo_x, lo_y, cell]), side, start, ids, stamp, incl[:n_incl].copy()


@njit(cache=True, inline="always")
def _obstacle_blocks(o: int, ax: float, ay: float, bx: float, by: float, point: bool, tc: np.ndarray,
                     ti: np.ndarray, tf: np.ndarray, tol: float) -> bool:
    if o < tc.shape[0]:
        r = tc[o, 2] - tol
        if r <= 0:
            return False
        d2 = (ax - tc[o, 0]) ** 2 + (ay - tc[o, 1]) ** 2 if point else _ps_d2(tc[o, 0], tc[o, 1], ax, ay, bx, by)
        return d2 < r * r
    z = o - tc.shape[0]
    if point:
        return point_blocked(ax, ay, z, ti, tf, tol)
    return segment_blocked(ax, ay, bx, by, z, ti, tf, tol)


@njit(cache=True, inline="always")
def _clear(ax: float, ay: float, bx: float, by: float, point: bool, tc: np.ndarray, ti: np.ndarray,
           tf: np.ndarray, tol: float, gf: np.ndarray, side: int, start: np.ndarray, ids: np.ndarray,
           stamp: np.ndarray, incl: np.ndarray) -> bool:
    """Whether the point a (``point``) or the leg a→b is clear of every obstacle: the cells the
    leg crosses are walked in order (a blocked leg is usually blocked near its start), each
    obstacle tested once; operating areas are tested whatever the cells."""
    lo_x, lo_y, cell = gf[0], gf[1], gf[2]
    for q in range(incl.size):
        if _obstacle_blocks(incl[q], ax, ay, bx, by, point, tc, ti, tf, tol):
            return False
    stamp[-1] += 1
    q = stamp[-1]
    fx, fy = (ax - lo_x) / cell, (ay - lo_y) / cell
    cx, cy = min(max(int(fx), 0), side - 1), min(max(int(fy), 0), side - 1)
    if point:
        for s in range(start[cx * side + cy], start[cx * side + cy + 1]):
            if _obstacle_blocks(ids[s], ax, ay, bx, by, True, tc, ti, tf, tol):
                return False
        return True
    gx, gy = (bx - lo_x) / cell, (by - lo_y) / cell
    ex, ey = min(max(int(gx), 0), side - 1), min(max(int(gy), 0), side - 1)
    dx, dy = gx - fx, gy - fy
    step_x = 1 if dx > 0 else -1
    step_y = 1 if dy > 0 else -1
    t_dx = abs(1.0 / dx) if dx != 0 else np.inf
    t_dy = abs(1.0 / dy) if dy != 0 else np.inf
    t_x = ((cx + 1 if step_x > 0 else cx) - fx) / dx if dx != 0 else np.inf
    t_y = ((cy + 1 if step_y > 0 else cy) - fy) / dy if dy != 0 else np.inf
    for _ in range(4 * side + 4):
        c = cx * side + cy
        for s in range(start[c], start[c + 1]):
            o = ids[s]
            if stamp[o] == q:
                continue
            stamp[o] = q
            if _obstacle_blocks(o, ax, ay, bx, by, False, tc, ti, tf, tol):
                return False
        if cx == ex and cy == ey:
            break
        if t_x < t_y:
            if t_x > 1.0:
                break
            cx += step_x
            t_x += t_dx
        else:
            if t_y > 1.0:
                break
            cy += step_y
            t_y += t_dy
        if cx < 0 or cx >= side or cy < 0 or cy >= side:
            break
    return True


@njit(cache=True, inline="always")
def _in_wedge(nx: float, ny: float, full: float, n1x: float, n1y: float, n2x: float, n2y: float) -> bool:
    """Is the unit normal n within the disc's cone from n1 to n2 (counter-clockwise, < π)? Threat
    circles have a full cone (``full`` = 1). Scalars, not a row: a row view costs reference counts."""
    if full > 0.5:
        return True
    return n1x * ny - n1y * nx >= -1e-9 and nx * n2y - ny * n2x >= -1e-9


@njit(cache=True, inline="always")
def _dist(ax: float, ay: float, bx: float, by: float) -> float:
    return math.sqrt((bx - ax) * (bx - ax) + (by - ay) * (by - ay))


# node columns of the search: floats (x, y, normal angle, straight leg length, distance from the
# start) and ints (disc, partner at the straight leg's other end, next node of the disc, arc
# neighbours, predecessor, closed)
FX, FY, FA, FL, FG = 0, 1, 2, 3, 4
ID, IP, IL, IPREV, INEXT, IPRED, ICLOSED = 0, 1, 2, 3, 4, 5, 6
STRAIGHT, ARC_FORWARD, ARC_BACK = 0.0, 1.0, 2.0     # a heap entry's leg: straight, or an arc either way


@njit(cache=True)
def _node(fl: np.ndarray, it: np.ndarray, count: int, head: np.ndarray, x: float, y: float, d: int,
          ang: float, partner: int, length: float) -> tuple[np.ndarray, np.ndarray, int]:
    """A new node (on disc ``d``, or -1), linked into its disc's list; returns the arrays and count."""
    fl, it = _grow(fl, count + 1), _grow(it, count + 1)
    fl[count, FX], fl[count, FY], fl[count, FA], fl[count, FL], fl[count, FG] = x, y, ang, length, np.inf
    it[count, ID], it[count, IP], it[count, IPREV], it[count, INEXT], it[count, IPRED], it[count, ICLOSED] = \
        d, partner, -1, -1, -1, 0
    it[count, IL] = -1
    if d >= 0:
        it[count, IL] = head[d]
        head[d] = count
    return fl, it, count + 1


@njit(cache=True)
def _push(heap: np.ndarray, size: int, f: float, w: float, u: int, v: int, leg: float) -> tuple[np.ndarray, int]:
    heap = _grow(heap, size + 1)
    heap[size, 0], heap[size, 1], heap[size, 2], heap[size, 3], heap[size, 4] = f, w, u, v, leg
    i = size
    while i > 0:
        parent = (i - 1) // 2
        if heap[parent, 0] <= heap[i, 0]:
            break
        for c in range(5):
            heap[parent, c], heap[i, c] = heap[i, c], heap[parent, c]
        i = parent
    return heap, size + 1


@njit(cache=True)
def _pop(heap: np.ndarray, size: int) -> int:
    """Move the smallest entry to row ``size - 1`` (the caller reads it there); the rest stays a heap."""
    last = size - 1
    for c in range(5):
        heap[0, c], heap[last, c] = heap[last, c], heap[0, c]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= last:
            break
        c_ = left + 1 if left + 1 < last and heap[left + 1, 0] < heap[left, 0] else left
        if heap[i, 0] <= heap[c_, 0]:
            break
        for c in range(5):
            heap[c_, c], heap[i, c] = heap[i, c], heap[c_, c]
        i = c_
    return last


@njit(cache=True)
def _tangents_to(ex: float, ey: float, disc: np.ndarray, d: int) -> tuple[int, np.ndarray]:
    """The (up to 2) tangent points from (ex, ey) to disc ``d`` whose normals lie in its cone:
    (count, rows of (x, y, normal angle))."""
    out = np.empty((2, 3))
    cx, cy, r = disc[d, 0], disc[d, 1], disc[d, 2]
    rx, ry = ex - cx, ey - cy
    dist = math.sqrt(rx * rx + ry * ry)
    count = 0
    if dist < r or dist == 0.0:
        return 0, out
    cb = r / dist
    sb = math.sqrt(max(1.0 - cb * cb, 0.0))
    ux, uy = rx / dist, ry / dist
    for sgn in (1.0, -1.0):
        mx, my = cb * ux - sgn * sb * uy, cb * uy + sgn * sb * ux
        if _in_wedge(mx, my, disc[d, 3], disc[d, 4], disc[d, 5], disc[d, 6], disc[d, 7]):
            out[count, 0], out[count, 1], out[count, 2] = cx + r * mx, cy + r * my, math.atan2(my, mx)
            count += 1
    return count, out


@njit(cache=True)
def free_path_search(ps: np.ndarray, pf: np.ndarray, discs: np.ndarray, tc: np.ndarray, ti: np.ndarray,
                     tf: np.ndarray, bound: float, ext: np.ndarray, tol: float
                     ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The shortest path from ``ps`` to ``pf`` along tangents and arcs of ``discs`` that enters no
    threat circle (``tc``: x, y, r) and no zone (the packed ``ti``/``tf``): A* (the straight distance to the target is
    the heuristic) over the tangent visibility graph, built lazily. A disc's tangents to every disc
    not yet reached are made when the search first reaches it, and a leg's or an arc's clearance
    is tested only when the search takes it: most of the graph of a dense world is never made.
    Tangents that cannot lie on a path no longer than ``bound`` (|ps u| + |u w| + |w pf|) are left
    out; the clearance grid covers ``ext``.

    ``discs`` rows: (x, y, r, full, n1x, n1y, n2x, n2y, own): a threat circle (full = 1) or the disc
    of radius ``margin`` round a polygon corner, whose tangent normals must lie in the cone n1..n2;
    ``own`` its obstacle (threat t as t, zone z as T + z: the obstacle its arcs lie on).
    Returns (length, chain of node ids start..target, node x, node y, node disc (-1: start,
    target)); the length is inf when no path within the bound exists.
    """
    gf, side, start, ids, stamp, incl = _make_grid(ext, tc, ti, tf)
    k = discs.shape[0]
    head = np.full(k, -1, dtype=np.int64)
    active = np.zeros(k, dtype=np.bool_)
    arcs_free = np.full(k, -1, dtype=np.int64)        # 1: no obstacle near the disc, its arcs need no test
    reach = np.empty((k, 2))                          # |ps c| - 2 r and |c pf| - 2 r of each disc
    for d in range(k):
        reach[d, 0] = _dist(ps[0], ps[1], discs[d, 0], discs[d, 1]) - 2.0 * discs[d, 2]
        reach[d, 1] = _dist(discs[d, 0], discs[d, 1], pf[0], pf[1]) - 2.0 * discs[d, 2]
    # the discs a leg within the bound can touch: |ps c| + |c pf| - 2 r - 2 r' <= bound (the pair's test
    # in _activate, through the triangle inequality); the others are never looked at again
    r_max = discs[:, 2].max() if k else 0.0
    near = np.nonzero(reach[:, 0] + reach[:, 1] <= bound + 2.0 * r_max)[0]
    fl = np.empty((256, 5))
    it = np.empty((256, 7), dtype=np.int64)
    fl, it, count = _node(fl, it, 0, head, ps[0], ps[1], -1, 0.0, -1, 0.0)
    fl, it, count = _node(fl, it, count, head, pf[0], pf[1], -1, 0.0, -1, 0.0)
    heap = np.empty((256, 5))
    size = 0
    straight = _dist(ps[0], ps[1], pf[0], pf[1])
    heap, size = _push(heap, size, straight, straight, 0, 1, STRAIGHT)
    for d in range(k):
        n_t, pts = _tangents_to(ps[0], ps[1], discs, d)
        for q in range(n_t):
            w = _dist(ps[0], ps[1], pts[q, 0], pts[q, 1])
            h = _dist(pts[q, 0], pts[q, 1], pf[0], pf[1])
            if w + h <= bound:
                fl, it, count = _node(fl, it, count, head, pts[q, 0], pts[q, 1], d, pts[q, 2], 0, w)
                heap, size = _push(heap, size, w + h, w, 0, count - 1, STRAIGHT)
    fl[0, FG] = 0.0
    it[0, ICLOSED] = 1
    while size > 0:
        row = _pop(heap, size)
        size = row
        w, u, v, leg = heap[row, 1], int(heap[row, 2]), int(heap[row, 3]), heap[row, 4]
        if it[v, ICLOSED] == 1:
            continue
        if leg == STRAIGHT:
            if not _clear(fl[u, FX], fl[u, FY], fl[v, FX], fl[v, FY], False, tc, ti, tf, tol, gf, side, start, ids,
                          stamp, incl):
                continue
        else:
            d = it[v, ID]
            a0 = fl[u, FA] if leg == ARC_FORWARD else fl[v, FA]
            span = w / discs[d, 2] if discs[d, 2] > 0 else 0.0
            if arcs_free[d] < 0:
                arcs_free[d] = _disc_free(d, discs, tc, ti, tf, tol, gf, side, start, ids, incl)
            if arcs_free[d] == 0 and not _arc_clear(discs[d, 0], discs[d, 1], discs[d, 2], a0, span, tc, ti, tf, tol, gf, side, start,
                              ids, stamp, incl):
                continue
        fl[v, FG] = fl[u, FG] + w
        it[v, IPRED] = u
        it[v, ICLOSED] = 1
        if v == 1:
            break
        d = it[v, ID]
        if d >= 0 and not active[d]:
            fl, it, count = _activate(d, fl, it, count, head, active, discs, reach, near, ps, pf, bound)
        g = fl[v, FG]
        p = it[v, IP]
        if p >= 0 and it[p, ICLOSED] == 0:
            h = _dist(fl[p, FX], fl[p, FY], pf[0], pf[1])
            if g + fl[v, FL] + h <= bound * (1 + 1e-12):
                heap, size = _push(heap, size, g + fl[v, FL] + h, fl[v, FL], v, p, STRAIGHT)
        for nb, forward in ((it[v, INEXT], True), (it[v, IPREV], False)):
            if nb < 0 or it[nb, ICLOSED] == 1:
                continue
            span = ((fl[nb, FA] - fl[v, FA]) if forward else (fl[v, FA] - fl[nb, FA])) % (2.0 * math.pi)
            wa = discs[d, 2] * span
            h = _dist(fl[nb, FX], fl[nb, FY], pf[0], pf[1])
            heap, size = _push(heap, size, g + wa + h, wa, v, nb, ARC_FORWARD if forward else ARC_BACK)
    length = fl[1, FG]
    chain = np.empty(0, dtype=np.int64)
    if np.isfinite(length):
        steps = 1
        v = 1
        while v != 0:
            v = it[v, IPRED]
            steps += 1
        chain = np.empty(steps, dtype=np.int64)
        v = 1
        for c in range(steps - 1, -1, -1):
            chain[c] = v
            v = it[v, IPRED] if v != 0 else 0
    return length, chain, fl[:count, FX].copy(), fl[:count, FY].copy(), it[:count, ID].copy()


@njit(cache=True)
def _activate(d: int, fl: np.ndarray, it: np.ndarray, count: int, head: np.ndarray, active: np.ndarray,
              discs: np.ndarray, reach: np.ndarray, near: np.ndarray, ps: np.ndarray, pf: np.ndarray, bound: float
              ) -> tuple[np.ndarray, np.ndarray, int]:
    """The search reached disc ``d``: make its bitangents to every disc not reached yet (a reached
    one made them already) among those ``near`` the ellipse, its tangents to the target, and its arcs
    (angular neighbours)."""
    c1x, c1y, r1 = discs[d, 0], discs[d, 1], discs[d, 2]
    f1, a1x, a1y, b1x, b1y = discs[d, 3], discs[d, 4], discs[d, 5], discs[d, 6], discs[d, 7]
    s1, e1 = reach[d, 0], reach[d, 1]
    for e in near:
        if e == d or active[e]:
            continue
        # |ps u| + |u w| + |w pf| >= |ps c1| - 2 r1 + |c1 c2| + |c2 pf| - 2 r2 (and the other way)
        if min(s1 + reach[e, 1], reach[e, 0] + e1) > bound:
            continue
        c2x, c2y, r2 = discs[e, 0], discs[e, 1], discs[e, 2]
        rx, ry = c2x - c1x, c2y - c1y
        dist = math.sqrt(rx * rx + ry * ry)
        if dist <= abs(r1 - r2) or dist == 0.0 or min(s1 + reach[e, 1], reach[e, 0] + e1) + dist > bound:
            continue
        ux, uy = rx / dist, ry / dist
        for sign_r in (1.0, -1.0):
            cf = (r1 - sign_r * r2) / dist
            if abs(cf) > 1.0:
                continue
            sf = math.sqrt(max(1.0 - cf * cf, 0.0))
            for sgn in (1.0, -1.0):
                mx, my = cf * ux - sgn * sf * uy, cf * uy + sgn * sf * ux
                if not _in_wedge(mx, my, f1, a1x, a1y, b1x, b1y) or not _in_wedge(
                        sign_r * mx, sign_r * my, discs[e, 3], discs[e, 4], discs[e, 5], discs[e, 6], discs[e, 7]):
                    continue
                ax, ay = c1x + r1 * mx, c1y + r1 * my
                bx, by = c2x + sign_r * r2 * mx, c2y + sign_r * r2 * my
                w = _dist(ax, ay, bx, by)
                if min(_dist(ps[0], ps[1], ax, ay) + _dist(bx, by, pf[0], pf[1]),
                       _dist(ps[0], ps[1], bx, by) + _dist(ax, ay, pf[0], pf[1])) + w > bound:
                    continue
                fl, it, count = _node(fl, it, count, head, ax, ay, d, math.atan2(my, mx), count + 1, w)
                fl, it, count = _node(fl, it, count, head, bx, by, e, math.atan2(sign_r * my, sign_r * mx),
                                      count - 1, w)
    n_t, pts = _tangents_to(pf[0], pf[1], discs, d)
    for q in range(n_t):
        w = _dist(pts[q, 0], pts[q, 1], pf[0], pf[1])
        if _dist(ps[0], ps[1], pts[q, 0], pts[q, 1]) + w <= bound:
            fl, it, count = _node(fl, it, count, head, pts[q, 0], pts[q, 1], d, pts[q, 2], 1, w)
    # the disc's arcs: its nodes in angular order from the cone's start
    m = 0
    node = head[d]
    while node >= 0:
        m += 1
        node = it[node, IL]
    members = np.empty(m, dtype=np.int64)
    node = head[d]
    for q in range(m):
        members[q] = node
        node = it[node, IL]
    start = 0.0 if discs[d, 3] > 0.5 else math.atan2(discs[d, 5], discs[d, 4])
    keys = np.empty(m)
    for q in range(m):
        keys[q] = (fl[members[q], FA] - start) % (2.0 * math.pi)
    order = members[np.argsort(keys)]
    full = discs[d, 3] > 0.5
    for q in range(m):
        u = order[q]
        if q + 1 < m or (full and m > 1):
            it[u, INEXT] = order[(q + 1) % m]
        if q > 0 or (full and m > 1):
            it[u, IPREV] = order[(q - 1) % m]
    active[d] = True
    return fl, it, count


@njit(cache=True)
def _disc_free(d: int, discs: np.ndarray, tc: np.ndarray, ti: np.ndarray, tf: np.ndarray, tol: float,
               gf: np.ndarray, side: int, start: np.ndarray, ids: np.ndarray, incl: np.ndarray) -> int:
    """1 when no obstacle but the disc's own (``discs[d, 8]``) comes within its radius of the disc's
    boundary, so that no arc of it can be blocked (an obstacle whose forbidden set is farther than
    r from the centre cannot reach a point r from it: signed distances are 1-Lipschitz); else 0.
    Most corner discs are alone: their arcs then cost no test."""
    cx, cy, r, own = discs[d, 0], discs[d, 1], discs[d, 2], int(discs[d, 8])
    t_count = tc.shape[0]
    lo_x, lo_y, cell = gf[0], gf[1], gf[2]
    x0, x1 = min(max(int((cx - r - lo_x) / cell), 0), side - 1), min(max(int((cx + r - lo_x) / cell), 0), side - 1)
    y0, y1 = min(max(int((cy - r - lo_y) / cell), 0), side - 1), min(max(int((cy + r - lo_y) / cell), 0), side - 1)
    for gx in range(x0, x1 + 1):
        for gy in range(y0, y1 + 1):
            c = gx * side + gy
            for s in range(start[c], start[c + 1]):
                if not _apart(ids[s], own, cx, cy, r, tc, ti, tf, tol):
                    return 0
    for q in range(incl.size):
        if not _apart(incl[q], own, cx, cy, r, tc, ti, tf, tol):
            return 0
    return 1


@njit(cache=True)
def _apart(o: int, own: int, cx: float, cy: float, r: float, tc: np.ndarray, ti: np.ndarray, tf: np.ndarray,
           tol: float) -> bool:
    """Is obstacle ``o`` (not the disc's own) farther than r from the centre (c)?"""
    if o == own:
        return True
    t_count = tc.shape[0]
    if o < t_count:
        return math.hypot(cx - tc[o, 0], cy - tc[o, 1]) - tc[o, 2] >= r
    z = o - t_count
    return _signed(cx, cy, z, ti, tf) - _margin(ti, tf, z) > r + tol


@njit(cache=True)
def _arc_clear(cx: float, cy: float, r: float, a0: float, span: float, tc: np.ndarray, ti: np.ndarray,
               tf: np.ndarray, tol: float, gf: np.ndarray, side: int, start: np.ndarray, ids: np.ndarray,
               stamp: np.ndarray, incl: np.ndarray) -> bool:
    """Whether the arc of the disc from angle a0 through ``span`` is clear: no threat circle's
    crossing with it lies inside the span, and its samples are clear of every obstacle (a thin
    obstacle between samples is missed: the graph errs on the permissive side, which keeps the
    certificate a lower bound)."""
    if r <= tol:
        return True
    for t in range(tc.shape[0]):
        dx, dy = tc[t, 0] - cx, tc[t, 1] - cy
        dj = math.hypot(dx, dy)
        rj = tc[t, 2]
        if dj < 1e-12 and abs(rj - r) < 1e-12:
            continue                                   # the disc itself
        if dj >= r + rj or dj <= abs(r - rj):
            continue
        half = math.acos(min(max((r * r + dj * dj - rj * rj) / (2 * r * dj), -1.0), 1.0))
        mid = math.atan2(dy, dx)
        for b in (mid - half, mid + half):
            rel = (b - a0) % (2.0 * math.pi)
            if 0.0 < rel < span:
                return False
    for f in (0.25, 0.5, 0.75):
        ang = a0 + f * span
        if not _clear(cx + r * math.cos(ang), cy + r * math.sin(ang), 0.0, 0.0, True, tc, ti, tf, tol, gf, side,
                      start, ids, stamp, incl):
            return False
    return True
