"""The exact shortest threat-free path from start to target around circles (a visibility graph).

This is the planner's certificate (SPEC §2.1, §6): every feasible coded path is a threat-free path,
and its threat cost is 0, so its objective is at least ``(1 - k) × length``, and its length is at
least the shortest threat-free length computed here. ``(1 - k) × shortest`` is therefore a lower
bound on every feasible plan's cost, whatever the optimiser. The path itself is also prior
knowledge for the planner's bands (it says which side of each threat the optimum is likely on).

The shortest path around disjoint or overlapping disks runs along straight segments tangent to
circles and arcs of circles between tangent points (the "tangent visibility graph"): nodes are the
start, the target and the tangent points of every bitangent and point tangent that enters no circle;
edges are those segments and the arcs between angularly consecutive nodes of one circle that no
other circle covers. Dijkstra on it is exact. The graph is built with vectorised numpy (a plain
loop-by-loop version is kept as the test oracle) and searched by a small compiled Dijkstra. A path may touch a circle (the objective's gate is
strict), and the tolerance errs on the permissive side, which keeps the bound a bound.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from lavlink.plan import kernels
from lavlink.plan.geometry import Array

#: Relative tolerance (of the scene's size) for "does not enter a circle"; permissive on purpose.
TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class FreePath:
    """The shortest threat-free path: its length (inf when none exists) and its shape.

    ``points`` samples the path in map units, start to target (arcs sampled every ~2 degrees);
    empty when no threat-free path exists.
    """

    length: float
    points: Array

    @property
    def exists(self) -> bool:
        return math.isfinite(self.length)


def _point_tangents(p: Array, c: Array, r: float) -> list[Array]:
    """The points where the two tangents from ``p`` touch the circle (c, r); [] if p is inside."""
    rel = p - c
    d = math.hypot(*rel)
    if d < r:
        return []
    if d == r:
        return [p.copy()]
    cos_b = r / d
    sin_b = math.sqrt(max(1.0 - cos_b * cos_b, 0.0))
    e = rel / d
    perp = np.array([-e[1], e[0]])
    return [c + r * (cos_b * e + sin_b * perp), c + r * (cos_b * e - sin_b * perp)]


def _bitangents(c1: Array, r1: float, c2: Array, r2: float) -> list[tuple[Array, Array]]:
    """Tangent points (on circle 1, on circle 2) of the outer and, for disjoint circles, inner
    common tangents."""
    rel = c2 - c1
    d = math.hypot(*rel)
    out: list[tuple[Array, Array]] = []
    if d <= abs(r1 - r2) or d == 0:
        return out
    e = rel / d
    perp = np.array([-e[1], e[0]])
    for sign_r in (1.0, -1.0):          # +1: outer tangents, -1: inner (crossing) tangents
        cos_f = (r1 - sign_r * r2) / d
        if abs(cos_f) > 1.0:
            continue
        sin_f = math.sqrt(max(1.0 - cos_f * cos_f, 0.0))
        for s in (1.0, -1.0):
            normal = cos_f * e + s * sin_f * perp
            out.append((c1 + r1 * normal, c2 + sign_r * r2 * normal))
    return out


def _segments_clear(a: Array, b: Array, centres: Array, radii: Array, tol: float) -> Array:
    """For segments a[m] -> b[m], True where no circle's interior is entered (vectorised)."""
    if len(centres) == 0:
        return np.ones(len(a), dtype=bool)
    ab = b - a                                           # (M, 2)
    len2 = np.maximum((ab * ab).sum(axis=1), 1e-300)[:, None]
    ac = centres[None, :, :] - a[:, None, :]             # (M, K, 2)
    t = np.clip((ac * ab[:, None, :]).sum(axis=2) / len2, 0.0, 1.0)
    closest = a[:, None, :] + t[:, :, None] * ab[:, None, :]
    dist = np.hypot(*(closest - centres[None, :, :]).transpose(2, 0, 1))
    return np.all(dist >= radii[None, :] - tol, axis=1)


def shortest_free_path(start: Sequence[float], target: Sequence[float], centres: Array,
                       radii: Array) -> FreePath:
    """The shortest path from ``start`` to ``target`` that enters no circle (vectorised numpy)."""
    return shortest_free_paths(start, target, centres, np.asarray(radii, dtype=float)[None, :])[0]


def shortest_free_paths(start: Sequence[float], target: Sequence[float], centres: Array,
                        radii_sets: Array) -> list[FreePath]:
    """:func:`shortest_free_path` for several radii of the same circles at once ((R, K) radii).

    The graph has the same nodes and candidate edges for every set of radii (what differs is which
    exist and which are clear), so one pass of array operations serves all R: the numpy calls,
    not their size, are what one graph costs.
    """
    ps = np.asarray(start, dtype=float)
    pf = np.asarray(target, dtype=float)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii_sets = np.atleast_2d(np.asarray(radii_sets, dtype=float))
    n_sets, k = radii_sets.shape
    if k == 0:
        return [FreePath(length=float(np.hypot(*(pf - ps))), points=np.array([ps, pf]))] * n_sets
    tol = TOLERANCE * _scale(ps, pf, centres)
    ends = np.array([ps, pf])                                                  # (2, 2)
    end_rel = ends[:, None, :] - centres[None, :, :]                           # (2, K, 2)
    end_d = np.hypot(end_rel[..., 0], end_rel[..., 1])                         # (2, K)
    blocked_end: NDArray[np.bool_] = np.asarray(
        (end_d[None] < radii_sets[:, None, :] - tol).any(axis=(1, 2)))        # (R,)
    # --- nodes, the same layout for every set: start, target, point tangents, bitangents
    with np.errstate(invalid="ignore", divide="ignore"):     # an end on a centre: no tangents
        e = end_rel / end_d[..., None]
        cos_b = np.clip(radii_sets[:, None, :] / end_d[None], -1.0, 1.0)      # (R, 2, K)
    perp = np.stack([-e[..., 1], e[..., 0]], axis=-1)
    sin_b = np.sqrt(1.0 - cos_b**2)
    pt = np.stack([centres[None, None] + radii_sets[:, None, :, None]
                   * (cos_b[..., None] * e[None] + sgn * sin_b[..., None] * perp[None])
                   for sgn in (1.0, -1.0)], axis=3)                            # (R, 2, K, 2, 2)
    pt_nodes = pt.reshape(n_sets, -1, 2)                                       # (end, circle, sign)
    pt_valid = np.repeat((end_d[None] >= radii_sets[:, None, :]).reshape(n_sets, -1), 2, axis=1)
    pt_circle = np.tile(np.repeat(np.arange(k), 2), 2)
    pt_end = np.repeat([0, 1], 2 * k)
    upper = np.triu(np.ones((k, k), dtype=bool), 1)
    i_idx, j_idx = np.nonzero(upper)
    rel = centres[j_idx] - centres[i_idx]
    dd = np.hypot(rel[:, 0], rel[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        ue = rel / dd[:, None]
    uperp = np.stack([-ue[:, 1], ue[:, 0]], axis=1)
    r_i, r_j = radii_sets[:, i_idx], radii_sets[:, j_idx]                      # (R, P)
    pair_ok = dd[None] > np.abs(r_i - r_j)
    bt_a, bt_b, bt_ok = [], [], []
    for sign_r in (1.0, -1.0):
        with np.errstate(invalid="ignore", divide="ignore"):
            cos_f = (r_i - sign_r * r_j) / dd[None]
        usable = pair_ok & (np.abs(cos_f) <= 1.0)
        cos_f = np.where(usable, cos_f, 0.0)
        sin_f = np.sqrt(np.maximum(1.0 - cos_f**2, 0.0))
        for sgn in (1.0, -1.0):
            normal = cos_f[..., None] * ue[None] + sgn * sin_f[..., None] * uperp[None]   # (R, P, 2)
            bt_a.append(centres[i_idx][None] + r_i[..., None] * normal)
            bt_b.append(centres[j_idx][None] + sign_r * r_j[..., None] * normal)
            bt_ok.append(usable)
    m = 4 * len(i_idx)
    pts = np.concatenate([np.broadcast_to(ends, (n_sets, 2, 2)), pt_nodes,
                          np.concatenate(bt_a, axis=1), np.concatenate(bt_b, axis=1)], axis=1)  # (R, V, 2)
    bt_valid = np.concatenate(bt_ok, axis=1)
    valid = np.concatenate([np.ones((n_sets, 2), dtype=bool), pt_valid, bt_valid, bt_valid], axis=1)
    circle = np.concatenate([[-1, -1], pt_circle, np.tile(i_idx, 4), np.tile(j_idx, 4)])
    first_bt = 2 + 4 * k
    seg_a = np.concatenate([[0], pt_end, first_bt + np.arange(m)])
    seg_b = np.concatenate([[1], 2 + np.arange(4 * k), first_bt + m + np.arange(m)])
    # --- usable nodes: valid and not inside another circle
    diff = pts[:, :, None, :] - centres[None, None, :, :]                      # (R, V, K, 2)
    inside = np.hypot(diff[..., 0], diff[..., 1]) < radii_sets[:, None, :] - tol
    own = circle >= 0
    inside[:, np.nonzero(own)[0], circle[own]] = False
    node_ok = valid & ~inside.any(axis=2)                                       # (R, V)
    # --- straight edges: both ends usable and no circle's interior entered
    a_pts, b_pts = pts[:, seg_a], pts[:, seg_b]                                 # (R, S, 2)
    ab = b_pts - a_pts
    len2 = np.maximum((ab * ab).sum(axis=2), 1e-300)
    ac = centres[None, None] - a_pts[:, :, None, :]                             # (R, S, K, 2)
    t = np.clip((ac * ab[:, :, None, :]).sum(axis=3) / len2[..., None], 0.0, 1.0)
    off = ac - t[..., None] * ab[:, :, None, :]
    clear = (np.hypot(off[..., 0], off[..., 1]) >= radii_sets[:, None, :] - tol).all(axis=2)
    keep: NDArray[np.bool_] = node_ok[:, seg_a] & node_ok[:, seg_b] & clear   # (R, S)
    seg_w = np.sqrt(len2)
    # --- arcs between angularly consecutive usable nodes of one circle (per set)
    member = own[None] & node_ok
    set_of, node = np.nonzero(member)
    mc = circle[node]
    cx = centres[mc]
    ang = np.arctan2(pts[set_of, node, 1] - cx[:, 1], pts[set_of, node, 0] - cx[:, 0])
    order = np.lexsort((ang, mc, set_of))
    set_of, node, mc, ang = set_of[order], node[order], mc[order], ang[order]
    group = set_of * k + mc
    count = len(node)
    new_group = np.r_[True, group[1:] != group[:-1]] if count else np.zeros(0, dtype=bool)
    first_of = np.nonzero(new_group)[0]
    first_idx = np.repeat(first_of, np.diff(np.r_[first_of, count]))
    last = np.r_[group[1:] != group[:-1], True] if count else np.zeros(0, dtype=bool)
    nxt = np.where(last, first_idx, np.arange(1, count + 1)) if count else np.zeros(0, dtype=int)
    span = np.mod(ang[nxt] - ang, 2 * math.pi) if count else np.zeros(0)
    arc_ok = (node != node[nxt]) & (span > 0) if count else np.zeros(0, dtype=bool)
    if count:
        r_own = radii_sets[set_of, mc][:, None]                                 # (A, 1)
        r_all = radii_sets[set_of]                                              # (A, K)
        cj = centres[None, :, :] - centres[mc][:, None, :]                      # (A, K, 2)
        dj = np.hypot(cj[..., 0], cj[..., 1])
        other = np.arange(k)[None, :] != mc[:, None]
        crossing = (dj < r_own + r_all) & (dj > np.abs(r_own - r_all)) & other
        with np.errstate(invalid="ignore", divide="ignore"):
            half = np.arccos(np.clip((r_own**2 + dj**2 - r_all**2) / (2 * r_own * dj), -1.0, 1.0))
        half = np.where(crossing, half, 0.0)      # no NaN: np.mod is slow on them
        mid = np.arctan2(cj[..., 1], cj[..., 0])
        rel_b = np.concatenate([mid - half, mid + half], axis=1) - ang[:, None]
        rel_b -= 2 * math.pi * np.floor(rel_b / (2 * math.pi))
        blocked = np.any(np.concatenate([crossing, crossing], axis=1) & (rel_b > 0) & (rel_b < span[:, None]),
                         axis=1)
        mid_ang = ang + span / 2
        mid_pt = centres[mc] + r_own * np.column_stack([np.cos(mid_ang), np.sin(mid_ang)])
        dm = np.hypot(*(mid_pt[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
        covered = (dm < r_all - tol) & other
        arc_ok &= ~blocked & ~covered.any(axis=1)
    arc_w = radii_sets[set_of, mc] * span if count else np.zeros(0)
    out = []
    v_count = pts.shape[1]
    for r in range(n_sets):
        if blocked_end[r]:
            out.append(FreePath(length=math.inf, points=np.zeros((0, 2))))
            continue
        ks = keep[r]
        sel = arc_ok & (set_of == r)
        u, w = node[sel], node[nxt][sel]
        e_a, e_b = seg_a[ks], seg_b[ks]
        rows = np.concatenate([e_a, u, e_b, w])
        cols = np.concatenate([e_b, w, e_a, u])
        weights = np.concatenate([seg_w[r][ks], arc_w[sel], seg_w[r][ks], arc_w[sel]])
        dist, pred = kernels.dense_dijkstra(v_count, rows, cols, weights, 0, 1)
        length = float(dist[1])
        if not math.isfinite(length):
            out.append(FreePath(length=math.inf, points=np.zeros((0, 2))))
            continue
        chain = [1]
        while chain[-1] != 0:
            chain.append(int(pred[chain[-1]]))
        chain.reverse()
        out.append(FreePath(length=length, points=_sample(chain, pts[r], circle, centres, radii_sets[r])))
    return out


def _sample(chain: list[int], pts: Array, circle: Array, centres: Array, radii: Array) -> Array:
    """The path through ``chain``'s nodes in map units, arcs sampled every ~2 degrees."""
    out = [pts[0]]
    for u, v in zip(chain, chain[1:]):
        if circle[u] >= 0 and circle[u] == circle[v] and u != v:
            # an arc of the circle (a bitangent never joins two points of one circle): the short way
            c, r = centres[circle[u]], radii[circle[u]]
            a0 = math.atan2(pts[u, 1] - c[1], pts[u, 0] - c[0])
            a1 = math.atan2(pts[v, 1] - c[1], pts[v, 0] - c[0])
            span = (a1 - a0 + math.pi) % (2 * math.pi) - math.pi
            steps = max(2, int(abs(span) / math.radians(2)) + 1)
            th = a0 + np.linspace(0.0, span, steps)[1:]
            out += list(c + r * np.column_stack([np.cos(th), np.sin(th)]))
        else:
            out.append(pts[v])
    return np.array(out)


def _scale(ps: Array, pf: Array, centres: Array) -> float:
    return max(float(np.abs(np.vstack([ps[None], pf[None], centres])).max()), 1.0)


def _endpoint_inside(ps: Array, pf: Array, centres: Array, radii: Array, tol: float) -> bool:
    if len(centres) == 0:
        return False
    return bool(np.any(np.hypot(*(centres - ps).T) < radii - tol) or
                np.any(np.hypot(*(centres - pf).T) < radii - tol))


def shortest_free_path_reference(start: Sequence[float], target: Sequence[float], centres: Array,
                       radii: Array) -> FreePath:
    """The same, node by node and arc by arc in plain Python (the test oracle)."""
    ps = np.asarray(start, dtype=float)
    pf = np.asarray(target, dtype=float)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    scale = max(float(np.abs(np.vstack([ps, pf, centres])).max()) if len(centres) else 0.0,
                float(np.abs(np.concatenate([ps, pf])).max()), 1.0)
    tol = TOLERANCE * scale
    inside = np.hypot(*(centres - ps).T) < radii - tol if len(centres) else np.zeros(0, bool)
    inside_t = np.hypot(*(centres - pf).T) < radii - tol if len(centres) else np.zeros(0, bool)
    if inside.any() or inside_t.any():
        return FreePath(length=math.inf, points=np.zeros((0, 2)))

    # Nodes: 0 = start, 1 = target, then tangent points (point, circle index).
    nodes: list[Array] = [ps, pf]
    circle_of: list[int] = [-1, -1]
    seg_a: list[int] = []
    seg_b: list[int] = []

    def add(p: Array, circle: int) -> int:
        nodes.append(p)
        circle_of.append(circle)
        return len(nodes) - 1

    seg_a.append(0)
    seg_b.append(1)
    for i, (c, r) in enumerate(zip(centres, radii)):
        for end in (0, 1):
            for q in _point_tangents(nodes[end], c, r):
                seg_a.append(end)
                seg_b.append(add(q, i))
    for i in range(len(centres)):
        for j in range(i + 1, len(centres)):
            for q1, q2 in _bitangents(centres[i], radii[i], centres[j], radii[j]):
                seg_a.append(add(q1, i))
                seg_b.append(add(q2, j))
    pts = np.array(nodes)
    a_idx, b_idx = np.array(seg_a), np.array(seg_b)
    # A tangent point inside another circle can never be on a free path.
    node_ok = np.ones(len(pts), dtype=bool)
    if len(centres):
        d_nodes = np.hypot(*(pts[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
        own = np.array(circle_of)
        blocked = d_nodes < radii[None, :] - tol
        blocked[np.arange(len(pts))[own >= 0], own[own >= 0]] = False
        node_ok = ~blocked.any(axis=1)
    clear = node_ok[a_idx] & node_ok[b_idx]
    clear[clear] = _segments_clear(pts[a_idx[clear]], pts[b_idx[clear]], centres, radii, tol)
    # edge (u, v) with u < v -> (length, arc or None); the shorter of two parallel edges is kept
    edges: dict[tuple[int, int], tuple[float, tuple[int, float, float] | None]] = {}

    def connect(u: int, v: int, length: float, arc: tuple[int, float, float] | None) -> None:
        key = (min(u, v), max(u, v))
        if u > v and arc is not None:          # store arcs oriented from key[0] to key[1]
            arc = (arc[0], arc[1] + arc[2], -arc[2])
        if key not in edges or length < edges[key][0]:
            edges[key] = (length, arc)

    for a_node, b_node in zip(a_idx[clear], b_idx[clear]):
        connect(int(a_node), int(b_node), float(math.hypot(*(pts[b_node] - pts[a_node]))), None)

    # Arcs: between angularly consecutive usable nodes of each circle, unless another circle covers
    # part of the arc (one of its crossings with this circle lies between them, or the arc's
    # midpoint is inside it).
    own = np.array(circle_of)
    for i, (c, r) in enumerate(zip(centres, radii)):
        members = np.nonzero((own == i) & node_ok)[0]
        if len(members) < 2:
            continue
        angles = np.arctan2(pts[members, 1] - c[1], pts[members, 0] - c[0])
        barriers = []
        for j, (cj, rj) in enumerate(zip(centres, radii)):
            if j == i:
                continue
            d = math.hypot(*(cj - c))
            if d >= r + rj or d <= abs(r - rj):
                continue
            half = math.acos(min(max((r * r + d * d - rj * rj) / (2 * r * d), -1.0), 1.0))
            mid = math.atan2(cj[1] - c[1], cj[0] - c[0])
            barriers += [mid - half, mid + half]
        order = np.argsort(angles)
        members, angles = members[order], angles[order]
        barrier_angles = np.array(barriers)
        others = np.arange(len(centres)) != i
        for m_i in range(len(members)):
            u, w = int(members[m_i]), int(members[(m_i + 1) % len(members)])
            a0 = float(angles[m_i])
            span = float((angles[(m_i + 1) % len(members)] - a0) % (2 * math.pi))
            if u == w or span == 0:
                continue
            rel_b = np.mod(barrier_angles - a0, 2 * math.pi)
            if np.any((rel_b > 0) & (rel_b < span)):
                continue
            mid_pt = c + r * np.array([math.cos(a0 + span / 2), math.sin(a0 + span / 2)])
            if others.any() and np.any(np.hypot(*(centres[others] - mid_pt).T) < radii[others] - tol):
                continue
            connect(u, w, r * span, (i, a0, span))
    keys = list(edges)
    weights = np.array([max(edges[e][0], 1e-300) for e in keys])
    graph = csr_matrix((weights, ([e[0] for e in keys], [e[1] for e in keys])), shape=(len(pts),) * 2)
    dist, pred = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    length = float(dist[1])
    if not math.isfinite(length):
        return FreePath(length=math.inf, points=np.zeros((0, 2)))
    chain = [1]
    while chain[-1] != 0:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    out = [pts[0]]
    for u, v in zip(chain, chain[1:]):
        _, arc = edges[(min(u, v), max(u, v))]
        if arc is None:
            out.append(pts[v])
            continue
        i, a0, span = arc
        if u > v:                                  # walk the stored arc backwards
            a0, span = a0 + span, -span
        steps = max(2, int(abs(span) / math.radians(2)) + 1)
        th = a0 + np.linspace(0.0, span, steps)[1:]
        out += list(centres[i] + radii[i] * np.column_stack([np.cos(th), np.sin(th)]))
    return FreePath(length=length, points=np.array(out))
