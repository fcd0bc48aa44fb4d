"""Compiled (numba) kernels of the planner's hot loops: the path objective and dp's layer costs.

The numpy code in :mod:`lavlink.plan.objective` is the oracle these kernels are tested against (to
1e-9 relative); the kernels exist because a population of 55 paths is too small for numpy's
per-call overhead (about 5 µs a call, 30 calls a generation) to pay off. They take plain arrays, so
that one compiled signature serves every scenario, and ``cache=True`` keeps the machine code on disk
(in ``__pycache__``) so that a new process — the bridge's first replan — loads it instead of
compiling it again.

The arithmetic follows the numpy implementation operation by operation (the same clamps, the same
order of the quadrature samples), so the two agree to rounding.

Threat data is passed as a "pair table" in CSR form: for segment ``i`` (from abscissa ``xs[i]`` to
``xs[i+1]``) the threats that can touch it, whatever the ordinates, are
``thr[ptr[i]:ptr[i+1]]`` (their along-track extent overlaps the segment's).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: SPEC §2's five quadrature fractions; repeated here as constants because numba freezes globals.
S0, S1, S2, S3, S4 = 0.1, 0.3, 0.5, 0.7, 0.9
DISTANCE_EPS = 1e-9
DISTANCE_EPS2 = DISTANCE_EPS * DISTANCE_EPS


@njit(cache=True, inline="always")
def _exposure(cx: float, cy: float, dx: float, dy: float, r2: float) -> float:
    """Sum over the five samples of (R/d)^4 for the segment (0,0)->(dx,dy) and centre (cx, cy)."""
    acc = 0.0
    for s in (S0, S1, S2, S3, S4):
        sx = cx - s * dx
        sy = cy - s * dy
        d2 = max(sx * sx + sy * sy, DISTANCE_EPS2)
        ratio = r2 / d2
        acc += ratio * ratio
    return acc


@njit(cache=True)
def _pair_gate(xa: float, ya: float, dx: float, dy: float, len2: float, y_min: float, y_max: float,
               ca: float, cc: float, r2: float) -> bool:
    """Does the segment (xa, ya) + s (dx, dy), s in [0, 1], enter the circle (ca, cc, sqrt(r2))?"""
    r = np.sqrt(r2)
    # exact quick reject: a segment whose ordinates all lie beyond the circle never enters it
    if y_max <= cc - r or y_min >= cc + r:
        return False
    cx = ca - xa
    cy = cc - ya
    u = (cx * dx + cy * dy) / max(len2, DISTANCE_EPS)
    u = min(max(u, 0.0), 1.0)
    ex = cx - u * dx
    ey = cy - u * dy
    return ex * ex + ey * ey < r2


@njit(cache=True)
def path_parts(y: np.ndarray, xs: np.ndarray, ptr: np.ndarray, thr: np.ndarray, ca: np.ndarray,
               cc: np.ndarray, r2: np.ndarray, deg: np.ndarray, k: float,
               cost: np.ndarray, threat_cost: np.ndarray, fuel: np.ndarray,
               infeasible: np.ndarray) -> None:
    """The objective of a (P, n) population into the four (P,) output arrays."""
    p_count, n = y.shape
    for p in range(p_count):
        total_threat = 0.0
        total_len = 0.0
        bad = False
        ya = 0.0
        for i in range(n + 1):
            yb = y[p, i] if i < n else 0.0
            xa = xs[i]
            dx = xs[i + 1] - xa
            dy = yb - ya
            len2 = dx * dx + dy * dy
            seg = np.sqrt(len2)
            total_len += seg
            y_min = min(ya, yb)
            y_max = max(ya, yb)
            seg_threat = 0.0
            for q in range(ptr[i], ptr[i + 1]):
                t = thr[q]
                if _pair_gate(xa, ya, dx, dy, len2, y_min, y_max, ca[t], cc[t], r2[t]):
                    bad = True
                    seg_threat += _exposure(ca[t] - xa, cc[t] - ya, dx, dy, r2[t]) * deg[t] * seg
            total_threat += seg_threat / 5.0
            ya = yb
        threat_cost[p] = total_threat
        fuel[p] = total_len
        cost[p] = k * total_threat + (1.0 - k) * total_len
        infeasible[p] = bad


@njit(cache=True)
def layer_costs(i: int, ga: np.ndarray, gb: np.ndarray, xs: np.ndarray, ptr: np.ndarray,
                thr: np.ndarray, ca: np.ndarray, cc: np.ndarray, r2: np.ndarray, deg: np.ndarray,
                k: float, feasible_only: bool, out: np.ndarray) -> None:
    """Cost of every segment i from ordinate ``ga[a]`` to ``gb[b]`` into ``out[a, b]``.

    With ``feasible_only`` a segment that enters a circle costs +inf and its quadrature is skipped
    (a feasible path's threat cost is 0, so only the length is needed).
    """
    xa = xs[i]
    dx = xs[i + 1] - xa
    for a in range(ga.size):
        ya = ga[a]
        for b in range(gb.size):
            yb = gb[b]
            dy = yb - ya
            len2 = dx * dx + dy * dy
            seg = np.sqrt(len2)
            y_min = min(ya, yb)
            y_max = max(ya, yb)
            gated = False
            threat = 0.0
            for q in range(ptr[i], ptr[i + 1]):
                t = thr[q]
                if _pair_gate(xa, ya, dx, dy, len2, y_min, y_max, ca[t], cc[t], r2[t]):
                    gated = True
                    if feasible_only:
                        break
                    threat += _exposure(ca[t] - xa, cc[t] - ya, dx, dy, r2[t]) * deg[t] * seg
            if feasible_only:
                out[a, b] = np.inf if gated else (1.0 - k) * seg
            else:
                out[a, b] = k * (threat / 5.0) + (1.0 - k) * seg


@njit(cache=True)
def grid_dp(grids: np.ndarray, xs: np.ndarray, ptr: np.ndarray, thr: np.ndarray, ca: np.ndarray,
            cc: np.ndarray, r2: np.ndarray, deg: np.ndarray, k: float, feasible_only: bool
            ) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """Exact minimum over paths whose ordinate j is one of ``grids[j]`` ((n, G), j = 0..n-1).

    Returns (grid index of each ordinate, optimal cost, forward values (n, G), backward values
    (n, G)): ``forward[j, g] + backward[j, g]`` is the cost of the best grid path through node
    (j, g), which is what dp's refinement uses to keep every near-optimal class of paths.
    """
    n, g = grids.shape
    start = np.zeros(1)
    costs = np.empty((n + 1, g, g))
    forward = np.empty((n, g))
    back = np.empty((n, g), dtype=np.int64)
    # segment 0: start -> layer 0
    first = np.empty((1, g))
    layer_costs(0, start, grids[0], xs, ptr, thr, ca, cc, r2, deg, k, feasible_only, first)
    for b in range(g):
        forward[0, b] = first[0, b]
    for i in range(1, n):
        layer_costs(i, grids[i - 1], grids[i], xs, ptr, thr, ca, cc, r2, deg, k, feasible_only, costs[i])
        for b in range(g):
            best = np.inf
            arg = 0
            for a in range(g):
                v = forward[i - 1, a] + costs[i, a, b]
                if v < best:
                    best = v
                    arg = a
            forward[i, b] = best
            back[i, b] = arg
    last = np.empty((g, 1))
    layer_costs(n, grids[n - 1], start, xs, ptr, thr, ca, cc, r2, deg, k, feasible_only, last)
    backward = np.empty((n, g))
    best = np.inf
    arg = 0
    for a in range(g):
        backward[n - 1, a] = last[a, 0]
        v = forward[n - 1, a] + last[a, 0]
        if v < best:
            best = v
            arg = a
    for i in range(n - 1, 0, -1):
        for a in range(g):
            bv = np.inf
            for b in range(g):
                v = costs[i, a, b] + backward[i, b]
                if v < bv:
                    bv = v
            backward[i - 1, a] = bv
    idx = np.empty(n, dtype=np.int64)
    idx[n - 1] = arg
    for i in range(n - 1, 0, -1):
        idx[i - 1] = back[i, idx[i]]
    return idx, best, forward, backward


@njit(cache=True, inline="always")
def _kth_smallest(row: np.ndarray, z: int, buf: np.ndarray) -> float:
    """The z-th smallest value of ``row`` (insertion sort: numba's sort is slow on 20 values)."""
    m = row.size
    for i in range(m):
        v = row[i]
        j = i - 1
        while j >= 0 and buf[j] > v:
            buf[j + 1] = buf[j]
            j -= 1
        buf[j + 1] = v
    return buf[z - 1]


@njit(cache=True)
def efwa_sparks(fireworks: np.ndarray, counts: np.ndarray, amps: np.ndarray, best: np.ndarray,
                lo: np.ndarray, hi: np.ndarray, z_u: np.ndarray, keys: np.ndarray,
                offsets: np.ndarray, base_u: np.ndarray, normals: np.ndarray,
                mapping: np.ndarray) -> np.ndarray:
    """EFWA's generation step on pre-drawn numbers (see :func:`lavlink.plan.efwa.generation_sparks`,
    the numpy oracle it must match): explosion sparks, Gaussian sparks, mapping into the box."""
    total, dims = keys.shape
    n_fw = fireworks.shape[0]
    out = np.empty((total, dims))
    row = 0
    for f in range(n_fw):
        for _ in range(counts[f]):
            for d in range(dims):
                out[row, d] = fireworks[f, d]
            row += 1
    explosion = row
    buf = np.empty(dims)
    f = 0
    acc = counts[0] if n_fw > 0 else 0
    for s in range(total):
        z = max(1, int(np.rint(dims * z_u[s])))
        threshold = _kth_smallest(keys[s], z, buf)
        if s < explosion:
            # which firework this spark belongs to: rows were laid out owner by owner
            while s >= acc:
                f += 1
                acc += counts[f]
            for d in range(dims):
                if keys[s, d] <= threshold:
                    out[s, d] = fireworks[f, d] + amps[f, d] * (2.0 * offsets[s, d] - 1.0)
        else:
            g = s - explosion
            b = min(int(base_u[g] * n_fw), n_fw - 1)
            e = normals[g]
            for d in range(dims):
                x = fireworks[b, d]
                if keys[s, d] <= threshold:
                    x = x + (best[d] - x) * e
                out[s, d] = x
        for d in range(dims):
            if out[s, d] < lo[d] or out[s, d] > hi[d]:
                out[s, d] = lo[d] + mapping[s, d] * (hi[d] - lo[d])
    return out


@njit(cache=True)
def _seg_clear(ax: float, ay: float, bx: float, by: float, centres: np.ndarray, radii: np.ndarray,
               tol: float) -> bool:
    dx = bx - ax
    dy = by - ay
    len2 = max(dx * dx + dy * dy, 1e-300)
    for k in range(radii.size):
        cx = centres[k, 0] - ax
        cy = centres[k, 1] - ay
        t = min(max((cx * dx + cy * dy) / len2, 0.0), 1.0)
        ex = cx - t * dx
        ey = cy - t * dy
        if np.sqrt(ex * ex + ey * ey) < radii[k] - tol:
            return False
    return True


@njit(cache=True)
def visibility_graph(ps: np.ndarray, pf: np.ndarray, centres: np.ndarray, radii: np.ndarray,
                     tol: float) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Shortest threat-free path from ``ps`` to ``pf`` around circles on the tangent visibility
    graph (see :mod:`lavlink.plan.visibility`).

    Returns (length, node chain start->target, node points (V, 2), node circle (V,), -1 for the
    start and target); the length is inf (and the chain empty) when no threat-free path exists.
    """
    k_count = radii.size
    cap = 2 + 4 * k_count + 4 * k_count * max(k_count - 1, 0)
    pts = np.empty((cap, 2))
    circ = np.full(cap, -1, dtype=np.int64)
    seg_a = np.empty(cap, dtype=np.int64)
    seg_b = np.empty(cap, dtype=np.int64)
    pts[0] = ps
    pts[1] = pf
    v = 2
    m = 0
    seg_a[m] = 0
    seg_b[m] = 1
    m += 1
    for i in range(k_count):
        cx, cy, r = centres[i, 0], centres[i, 1], radii[i]
        for end in range(2):
            px, py = pts[end, 0], pts[end, 1]
            rx, ry = px - cx, py - cy
            d = np.sqrt(rx * rx + ry * ry)
            if d < r:
                continue
            cos_b = r / d
            sin_b = np.sqrt(max(1.0 - cos_b * cos_b, 0.0))
            ex, ey = rx / d, ry / d
            for s in (1.0, -1.0):
                nx = cos_b * ex - s * sin_b * ey
                ny = cos_b * ey + s * sin_b * ex
                pts[v, 0] = cx + r * nx
                pts[v, 1] = cy + r * ny
                circ[v] = i
                seg_a[m] = end
                seg_b[m] = v
                v += 1
                m += 1
    for i in range(k_count):
        for j in range(i + 1, k_count):
            rx = centres[j, 0] - centres[i, 0]
            ry = centres[j, 1] - centres[i, 1]
            d = np.sqrt(rx * rx + ry * ry)
            r1, r2 = radii[i], radii[j]
            if d <= abs(r1 - r2) or d == 0.0:
                continue
            ex, ey = rx / d, ry / d
            for sign_r in (1.0, -1.0):
                cos_f = (r1 - sign_r * r2) / d
                if abs(cos_f) > 1.0:
                    continue
                sin_f = np.sqrt(max(1.0 - cos_f * cos_f, 0.0))
                for s in (1.0, -1.0):
                    nx = cos_f * ex - s * sin_f * ey
                    ny = cos_f * ey + s * sin_f * ex
                    pts[v, 0] = centres[i, 0] + r1 * nx
                    pts[v, 1] = centres[i, 1] + r1 * ny
                    circ[v] = i
                    pts[v + 1, 0] = centres[j, 0] + sign_r * r2 * nx
                    pts[v + 1, 1] = centres[j, 1] + sign_r * r2 * ny
                    circ[v + 1] = j
                    seg_a[m] = v
                    seg_b[m] = v + 1
                    v += 2
                    m += 1
    # usable nodes: not inside another circle
    ok = np.ones(v, dtype=np.bool_)
    for q in range(v):
        for k in range(k_count):
            if k == circ[q]:
                continue
            dx = pts[q, 0] - centres[k, 0]
            dy = pts[q, 1] - centres[k, 1]
            if np.sqrt(dx * dx + dy * dy) < radii[k] - tol:
                ok[q] = False
                break
    w = np.full((v, v), np.inf)
    for e in range(m):
        a, b = seg_a[e], seg_b[e]
        if ok[a] and ok[b] and _seg_clear(pts[a, 0], pts[a, 1], pts[b, 0], pts[b, 1], centres, radii, tol):
            length = np.sqrt((pts[b, 0] - pts[a, 0]) ** 2 + (pts[b, 1] - pts[a, 1]) ** 2)
            if length < w[a, b]:
                w[a, b] = length
                w[b, a] = length
    two_pi = 2.0 * np.pi
    for i in range(k_count):
        cx, cy, r = centres[i, 0], centres[i, 1], radii[i]
        members = np.empty(v, dtype=np.int64)
        cnt = 0
        for q in range(v):
            if circ[q] == i and ok[q]:
                members[cnt] = q
                cnt += 1
        if cnt < 2:
            continue
        members = members[:cnt]
        ang = np.empty(cnt)
        for q in range(cnt):
            ang[q] = np.arctan2(pts[members[q], 1] - cy, pts[members[q], 0] - cx)
        order = np.argsort(ang)
        members = members[order]
        ang = ang[order]
        barriers = np.empty(2 * k_count)
        nb = 0
        for j in range(k_count):
            if j == i:
                continue
            dx = centres[j, 0] - cx
            dy = centres[j, 1] - cy
            d = np.sqrt(dx * dx + dy * dy)
            rj = radii[j]
            if d >= r + rj or d <= abs(r - rj):
                continue
            half = np.arccos(min(max((r * r + d * d - rj * rj) / (2.0 * r * d), -1.0), 1.0))
            mid = np.arctan2(dy, dx)
            barriers[nb] = mid - half
            barriers[nb + 1] = mid + half
            nb += 2
        for q in range(cnt):
            u = members[q]
            nxt = members[(q + 1) % cnt]
            a0 = ang[q]
            span = (ang[(q + 1) % cnt] - a0) % two_pi
            if u == nxt or span == 0.0:
                continue
            blocked = False
            for bq in range(nb):
                rel = (barriers[bq] - a0) % two_pi
                if rel > 0.0 and rel < span:
                    blocked = True
                    break
            if not blocked:
                mx = cx + r * np.cos(a0 + span / 2)
                my = cy + r * np.sin(a0 + span / 2)
                for k in range(k_count):
                    if k == i:
                        continue
                    dx = mx - centres[k, 0]
                    dy = my - centres[k, 1]
                    if np.sqrt(dx * dx + dy * dy) < radii[k] - tol:
                        blocked = True
                        break
            if not blocked:
                length = r * span
                if length < w[u, nxt]:
                    w[u, nxt] = length
                    w[nxt, u] = length
    # dense Dijkstra from the start
    dist = np.full(v, np.inf)
    pred = np.full(v, -1, dtype=np.int64)
    done = np.zeros(v, dtype=np.bool_)
    dist[0] = 0.0
    for _ in range(v):
        best = np.inf
        u = -1
        for q in range(v):
            if not done[q] and dist[q] < best:
                best = dist[q]
                u = q
        if u < 0 or u == 1:
            break
        done[u] = True
        for q in range(v):
            nd = best + w[u, q]
            if nd < dist[q]:
                dist[q] = nd
                pred[q] = u
    if not np.isfinite(dist[1]):
        return np.inf, np.zeros(0, dtype=np.int64), pts[:v].copy(), circ[:v].copy()
    chain = np.empty(v, dtype=np.int64)
    c = 0
    q = 1
    while q != -1:
        chain[c] = q
        c += 1
        q = pred[q]
    return dist[1], chain[:c][::-1].copy(), pts[:v].copy(), circ[:v].copy()


@njit(cache=True)
def refine_grids(grids: np.ndarray, keep: np.ndarray, best: np.ndarray, half: np.ndarray,
                 lo: np.ndarray, hi: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """dp's next grids: per dimension, ``points`` values spread evenly over the union of
    [v - half, v + half] (inside [lo, hi]) for the kept values v, plus the best path's value.

    Mirrors :func:`lavlink.plan.dp._refined_column` (the oracle). Returns (grids (n, points + 1),
    step of each dimension); a dimension with nothing kept is refined round ``best``.
    """
    n, g = grids.shape
    out = np.empty((n, points + 1))
    steps = np.empty(n)
    vals = np.empty(g)
    starts = np.empty(g)
    ends = np.empty(g)
    for j in range(n):
        m = 0
        for q in range(g):
            if keep[j, q]:
                vals[m] = grids[j, q]
                m += 1
        if m == 0:
            vals[0] = best[j]
            m = 1
        v = np.sort(vals[:m])
        # merged intervals
        c = 0
        for q in range(m):
            a = max(v[q] - half[j], lo[j])
            b = min(v[q] + half[j], hi[j])
            if c > 0 and a <= ends[c - 1]:
                ends[c - 1] = max(ends[c - 1], b)
            else:
                starts[c] = a
                ends[c] = b
                c += 1
        total = 0.0
        for q in range(c):
            total += ends[q] - starts[q]
        if total <= 0.0:
            for q in range(points + 1):
                out[j, q] = best[j]
            steps[j] = 0.0
            continue
        w = 0
        acc = 0.0
        for q in range(points):
            pos = total * q / (points - 1) if points > 1 else 0.0
            while w < c - 1 and pos > acc + (ends[w] - starts[w]):
                acc += ends[w] - starts[w]
                w += 1
            out[j, q] = min(starts[w] + (pos - acc), ends[w])
        out[j, points] = best[j]
        steps[j] = total / max(points - 1, 1)
    return out, steps


@njit(cache=True)
def efwa_allocate(fit: np.ndarray, bad: np.ndarray, m: int, a: float, b: float, a_hat: np.ndarray,
                  a_min: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spark counts and amplitudes of the fireworks, feasibility first.

    Mirrors, in one call, :func:`lavlink.plan.optimize.feasibility_ranked`,
    :func:`lavlink.plan.efwa.spark_counts`, :func:`lavlink.plan.efwa.amplitudes` and the
    minimal-amplitude floor (the oracles).
    """
    nf = fit.size
    ranked = fit.copy()
    n_bad = 0
    worst_feasible = -np.inf
    best_infeasible = np.inf
    for i in range(nf):
        if bad[i]:
            n_bad += 1
            best_infeasible = min(best_infeasible, fit[i])
        else:
            worst_feasible = max(worst_feasible, fit[i])
    if 0 < n_bad < nf:
        shift = worst_feasible - best_infeasible + max(abs(worst_feasible), 1.0) * 1e-9
        shift = max(shift, 0.0)
        for i in range(nf):
            if bad[i]:
                ranked[i] = fit[i] + shift
    worst = ranked.max()
    best = ranked.min()
    sum_worst = 0.0
    sum_best = 0.0
    for i in range(nf):
        sum_worst += worst - ranked[i]
        sum_best += ranked[i] - best
    eps = np.finfo(np.float64).eps
    counts = np.empty(nf, dtype=np.int64)
    amps = np.empty((nf, a_hat.size))
    for i in range(nf):
        s = m * (worst - ranked[i] + eps) / (sum_worst + eps)
        counts[i] = int(np.rint(min(max(s, a * m), b * m)))
        share = (ranked[i] - best + eps) / (sum_best + eps)
        for d in range(a_hat.size):
            amps[i, d] = max(share * a_hat[d], a_min[d])
    return counts, amps


@njit(cache=True)
def efwa_select(pool_fit: np.ndarray, pool_bad: np.ndarray, keep: int, u: np.ndarray) -> np.ndarray:
    """Elitism-random selection, feasibility first: the best, then ``keep - 1`` others by Floyd's
    algorithm on the uniforms ``u`` (mirrors :func:`lavlink.plan.efwa._selection`)."""
    size = pool_fit.size
    best = -1
    any_feasible = False
    for i in range(size):
        if not pool_bad[i]:
            any_feasible = True
            break
    for i in range(size):
        if any_feasible and pool_bad[i]:
            continue
        if best < 0 or pool_fit[i] < pool_fit[best]:
            best = i
    others = min(keep - 1, size - 1)
    idx = np.empty(others + 1, dtype=np.int64)
    idx[0] = best
    n = size - 1
    c = 0
    for j in range(n - others, n):
        v = min(int(u[c] * (j + 1)), j)
        for q in range(c):
            if idx[1 + q] == v:
                v = j
                break
        idx[1 + c] = v
        c += 1
    for q in range(others):
        if idx[1 + q] >= best:
            idx[1 + q] += 1
    return idx
