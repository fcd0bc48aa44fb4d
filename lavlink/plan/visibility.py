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
    ps = np.asarray(start, dtype=float)
    pf = np.asarray(target, dtype=float)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    tol = TOLERANCE * _scale(ps, pf, centres)
    if _endpoint_inside(ps, pf, centres, radii, tol):
        return FreePath(length=math.inf, points=np.zeros((0, 2)))
    k = len(radii)
    if k == 0:
        return FreePath(length=float(np.hypot(*(pf - ps))), points=np.array([ps, pf]))
    # --- nodes: start, target, point tangents (2 per end and circle), bitangents (4 per pair)
    ends = np.array([ps, pf])                                           # (2, 2)
    rel = ends[:, None, :] - centres[None, :, :]                        # (2, K, 2)
    d = np.hypot(rel[..., 0], rel[..., 1])
    cos_b = np.clip(radii[None, :] / d, -1.0, 1.0)
    sin_b = np.sqrt(1.0 - cos_b**2)
    e = rel / d[..., None]
    perp = np.stack([-e[..., 1], e[..., 0]], axis=-1)
    tangent = []
    for sgn in (1.0, -1.0):
        normal = cos_b[..., None] * e + sgn * sin_b[..., None] * perp
        tangent.append(centres[None] + radii[None, :, None] * normal)  # (2, K, 2)
    pt_nodes = np.stack(tangent, axis=2).reshape(-1, 2)                 # (end, circle, sign)
    pt_circle = np.tile(np.repeat(np.arange(k), 2), 2)
    pt_end = np.repeat([0, 1], 2 * k)
    i_idx, j_idx = np.triu_indices(k, 1)
    rel = centres[j_idx] - centres[i_idx]
    dd = np.hypot(rel[:, 0], rel[:, 1])
    ok_pair = dd > np.abs(radii[i_idx] - radii[j_idx])
    i_idx, j_idx, rel, dd = i_idx[ok_pair], j_idx[ok_pair], rel[ok_pair], dd[ok_pair]
    e = rel / dd[:, None]
    perp = np.stack([-e[:, 1], e[:, 0]], axis=1)
    bt_a, bt_b, bt_ci, bt_cj = [], [], [], []
    for sign_r in (1.0, -1.0):
        cos_f = (radii[i_idx] - sign_r * radii[j_idx]) / dd
        usable = np.abs(cos_f) <= 1.0
        sin_f = np.sqrt(np.maximum(1.0 - cos_f**2, 0.0))
        for sgn in (1.0, -1.0):
            normal = cos_f[:, None] * e + sgn * sin_f[:, None] * perp
            bt_a.append((centres[i_idx] + radii[i_idx, None] * normal)[usable])
            bt_b.append((centres[j_idx] + sign_r * radii[j_idx, None] * normal)[usable])
            bt_ci.append(i_idx[usable])
            bt_cj.append(j_idx[usable])
    bt_a_pts, bt_b_pts = np.concatenate(bt_a), np.concatenate(bt_b)
    m = len(bt_a_pts)
    pts = np.concatenate([ends, pt_nodes, bt_a_pts, bt_b_pts])
    circle = np.concatenate([[-1, -1], pt_circle, np.concatenate(bt_ci), np.concatenate(bt_cj)])
    first_bt = 2 + len(pt_nodes)
    seg_a = np.concatenate([[0], pt_end, first_bt + np.arange(m)])
    seg_b = np.concatenate([[1], 2 + np.arange(len(pt_nodes)), first_bt + m + np.arange(m)])
    # point tangents from an end inside a circle do not exist
    valid_seg = np.concatenate([[True], (d.reshape(-1) >= radii[np.tile(np.arange(k), 2)]).repeat(2),
                                np.ones(m, dtype=bool)])
    # --- usable nodes: not inside another circle
    dist_nodes = np.hypot(*(pts[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))   # (V, K)
    inside = dist_nodes < radii[None, :] - tol
    own = circle >= 0
    inside[np.nonzero(own)[0], circle[own]] = False
    node_ok = ~inside.any(axis=1)
    keep = valid_seg & node_ok[seg_a] & node_ok[seg_b]
    keep[keep] = _segments_clear(pts[seg_a[keep]], pts[seg_b[keep]], centres, radii, tol)
    e_a, e_b = seg_a[keep], seg_b[keep]
    e_w = np.hypot(*(pts[e_b] - pts[e_a]).T)
    # --- arcs between angularly consecutive usable nodes of each circle
    members = np.nonzero(own & node_ok)[0]
    ang = np.arctan2(pts[members, 1] - centres[circle[members], 1], pts[members, 0] - centres[circle[members], 0])
    order = np.lexsort((ang, circle[members]))
    members, ang, mc = members[order], ang[order], circle[members][order]
    nxt = np.arange(1, len(members) + 1)
    last = np.r_[mc[1:] != mc[:-1], True]                 # last member of its circle wraps to its first
    first_of = np.r_[0, np.nonzero(mc[1:] != mc[:-1])[0] + 1]
    first_idx = np.repeat(first_of, np.diff(np.r_[first_of, len(members)]))
    nxt = np.where(last, first_idx, nxt)
    nxt = np.minimum(nxt, len(members) - 1) if len(members) else nxt
    span = np.mod(ang[nxt] - ang, 2 * math.pi)
    arc_ok = (members != members[nxt]) & (span > 0)
    if len(members):
        # barriers: where another circle's boundary crosses this one
        cj = centres[None, :, :] - centres[mc][:, None, :]                       # (A, K, 2)
        dj = np.hypot(cj[..., 0], cj[..., 1])
        r_i = radii[mc][:, None]
        r_j = radii[None, :]
        crossing = (dj < r_i + r_j) & (dj > np.abs(r_i - r_j)) & (np.arange(k)[None, :] != mc[:, None])
        with np.errstate(invalid="ignore", divide="ignore"):
            half = np.arccos(np.clip((r_i**2 + dj**2 - r_j**2) / (2 * r_i * dj), -1.0, 1.0))
        mid = np.arctan2(cj[..., 1], cj[..., 0])
        barriers = np.concatenate([mid - half, mid + half], axis=1)              # (A, 2K)
        rel_b = np.mod(barriers - ang[:, None], 2 * math.pi)
        blocked = np.any(np.concatenate([crossing, crossing], axis=1) & (rel_b > 0) & (rel_b < span[:, None]),
                         axis=1)
        mid_ang = ang + span / 2
        mid_pt = centres[mc] + radii[mc][:, None] * np.column_stack([np.cos(mid_ang), np.sin(mid_ang)])
        dm = np.hypot(*(mid_pt[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
        covered = (dm < radii[None, :] - tol) & (np.arange(k)[None, :] != mc[:, None])
        arc_ok &= ~blocked & ~covered.any(axis=1)
    a_u, a_v = members[arc_ok], members[nxt][arc_ok]
    a_w = radii[mc][arc_ok] * span[arc_ok]
    rows = np.concatenate([e_a, a_u, e_b, a_v])
    cols = np.concatenate([e_b, a_v, e_a, a_u])
    weights = np.concatenate([e_w, a_w, e_w, a_w])
    dist, pred = kernels.dense_dijkstra(len(pts), rows, cols, weights, 0, 1)
    length = float(dist[1])
    if not math.isfinite(length):
        return FreePath(length=math.inf, points=np.zeros((0, 2)))
    chain = [1]
    while chain[-1] != 0:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    return FreePath(length=length, points=_sample(chain, pts, circle, centres, radii))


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
