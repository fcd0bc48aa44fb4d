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
FLOAT_EPS = float(np.finfo(np.float64).eps)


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
                k: float, feasible_only: bool, out: np.ndarray, extra: np.ndarray, use_extra: bool) -> None:
    """Cost of every segment i from ordinate ``ga[a]`` to ``gb[b]`` into ``out[a, b]``.

    With ``feasible_only`` a segment that enters a circle costs +inf and its quadrature is skipped
    (a feasible path's threat cost is 0, so only the length is needed). With ``use_extra``,
    ``extra[i, a, b]`` is added (what zones add: +inf or their weighted penalty, from
    :func:`lavlink.plan.zone_kernels.zone_layers`); without it the arithmetic is the threats' alone.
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
            if use_extra:
                out[a, b] += extra[i, a, b]


@njit(cache=True)
def grid_dp(grids: np.ndarray, xs: np.ndarray, ptr: np.ndarray, thr: np.ndarray, ca: np.ndarray,
            cc: np.ndarray, r2: np.ndarray, deg: np.ndarray, k: float, feasible_only: bool,
            extra: np.ndarray, use_extra: bool) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """Exact minimum over paths whose ordinate j is one of ``grids[j]`` ((n, G), j = 0..n-1);
    ``extra``/``use_extra``: what zones add to each layer (see :func:`layer_costs`).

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
    layer_costs(0, start, grids[0], xs, ptr, thr, ca, cc, r2, deg, k, feasible_only, first, extra, use_extra)
    for b in range(g):
        forward[0, b] = first[0, b]
    for i in range(1, n):
        layer_costs(i, grids[i - 1], grids[i], xs, ptr, thr, ca, cc, r2, deg, k, feasible_only, costs[i], extra,
                    use_extra)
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
    layer_costs(n, grids[n - 1], start, xs, ptr, thr, ca, cc, r2, deg, k, feasible_only, last, extra, use_extra)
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


@njit(cache=True)
def _insertion_sort(v: np.ndarray) -> None:
    """In place (numba's np.sort costs more than a second of compilation; these rows are short)."""
    for i in range(1, v.size):
        x = v[i]
        j = i - 1
        while j >= 0 and v[j] > x:
            v[j + 1] = v[j]
            j -= 1
        v[j + 1] = x


@njit(cache=True, inline="always")
def _kth_smallest(row: np.ndarray, z: int, buf: np.ndarray) -> float:
    """The z-th smallest value of ``row``, sorted in ``buf`` (scratch of the same size)."""
    buf[:] = row
    _insertion_sort(buf)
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
        v = vals[:m]
        _insertion_sort(v)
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
    eps = FLOAT_EPS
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


@njit(cache=True)
def dense_dijkstra(v: int, rows: np.ndarray, cols: np.ndarray, weights: np.ndarray, source: int,
                   target: int) -> tuple[np.ndarray, np.ndarray]:
    """Shortest distances and predecessors from ``source`` over directed edges rows -> cols (the
    shortest of parallel edges counts), stopping once ``target`` is settled: with the visibility
    graph's few hundred nodes a dense matrix beats building a scipy sparse graph."""
    w = np.full((v, v), np.inf)
    for e in range(rows.size):
        if weights[e] < w[rows[e], cols[e]]:
            w[rows[e], cols[e]] = weights[e]
    dist = np.full(v, np.inf)
    pred = np.full(v, -1, dtype=np.int64)
    done = np.zeros(v, dtype=np.bool_)
    dist[source] = 0.0
    for _ in range(v):
        best = np.inf
        u = -1
        for q in range(v):
            if not done[q] and dist[q] < best:
                best = dist[q]
                u = q
        if u < 0 or u == target:
            break
        done[u] = True
        for q in range(v):
            nd = best + w[u, q]
            if nd < dist[q]:
                dist[q] = nd
                pred[q] = u
    return dist, pred
