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


@njit(cache=True, inline="always")
def _segment(xa: float, xb: float, ya: float, yb: float, ptr_a: int, ptr_b: int, thr: np.ndarray,
             ca: np.ndarray, cc: np.ndarray, r2: np.ndarray, deg: np.ndarray,
             with_threat: bool) -> tuple[float, float, bool]:
    """(threat cost, length, gated) of one segment; the quadrature only when ``with_threat``."""
    dx = xb - xa
    dy = yb - ya
    len2_raw = dx * dx + dy * dy
    seg = np.sqrt(len2_raw)
    len2 = max(len2_raw, DISTANCE_EPS)
    threat = 0.0
    gated = False
    for q in range(ptr_a, ptr_b):
        t = thr[q]
        cx = ca[t] - xa
        cy = cc[t] - ya
        u = (cx * dx + cy * dy) / len2
        u = min(max(u, 0.0), 1.0)
        ex = cx - u * dx
        ey = cy - u * dy
        if ex * ex + ey * ey < r2[t]:
            gated = True
            if not with_threat:
                break
            threat += _exposure(cx, cy, dx, dy, r2[t]) * deg[t] * seg
    return threat / 5.0, seg, gated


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
            th, seg, gated = _segment(xs[i], xs[i + 1], ya, yb, ptr[i], ptr[i + 1], thr, ca, cc, r2,
                                      deg, True)
            total_threat += th
            total_len += seg
            bad = bad or gated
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
    for a in range(ga.size):
        for b in range(gb.size):
            th, seg, gated = _segment(xs[i], xs[i + 1], ga[a], gb[b], ptr[i], ptr[i + 1], thr, ca, cc,
                                      r2, deg, not feasible_only)
            if feasible_only:
                out[a, b] = np.inf if gated else (1.0 - k) * seg
            else:
                out[a, b] = k * th + (1.0 - k) * seg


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
