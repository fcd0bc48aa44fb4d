"""The shortest path round threat circles *and zones*: the certificate and the band's prior knowledge
in a world with polygon no-fly zones and an operating area.

The forbidden set of an exclusion polygon grown by its margin is bounded by straight offset edges
and arcs of radius ``margin`` round its convex corners; the allowed set of an operating area shrunk
by its margin, by offset edges and arcs round its reflex corners. A shortest path therefore runs
along straight legs tangent to those corner discs and to the threat circles, and along arcs of
them: the tangent visibility graph of :mod:`lavlink.plan.visibility`, with a disc of radius
``margin`` at every corner the path can wrap round. A corner's tangents must touch it from outside
the forbidden set: the tangent's normal lies in the corner's cone (between the normals of its two
edges), which also makes a margin of 0 work (the discs are points, the cones say how a path may
turn round them).

A graph over every pair of corners of 200 polygons would have millions of legs, so the search is
bounded by an ellipse: a leg u→w can lie on a path no longer than U only if
``|start u| + |u w| + |w target| <= U``, and discs and obstacles wholly outside the ellipse cannot
matter. U starts a few percent above the straight line and grows until a path within it is found;
that path is then the shortest (the test is exact, not a heuristic). Compiled:
:func:`lavlink.plan.zone_search.free_path_search`.

Worlds without zones keep the vectorised circle graph of :mod:`lavlink.plan.visibility`: the same
certificate to the last bit, so the same plans as before.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from lavlink.plan import zone_search
from lavlink.plan.geometry import Array
from lavlink.plan.visibility import TOLERANCE, FreePath
from lavlink.plan.zones import ZoneTable

#: the ellipse's first bound, as a multiple of the straight distance; then multiples of it in turn,
#: then none (a caller that knows about how long the path is starts just above that)
FIRST_BOUND = 1.05
FOLLOWING = (1.02, 1.1, 1.4, 2.5)
ARC_STEP_RAD = math.radians(2.0)
#: the margin a zone is grown by for the band's prior knowledge, per unit of growth, in coded steps
#: ΔL: a coded path cannot use a gap its chords cannot thread (circles are grown by their sagitta);
#: 1/8 closed most gaps of a 200-zone world, 1/32 measured best on the tuning worlds
ZONE_GROWTH_STEPS = 1 / 32


def _ellipse_box(ps: Array, pf: Array, bound: float) -> Array:
    """(x0, x1, y0, y1) round the ellipse |ps p| + |p pf| <= bound."""
    a = bound / 2
    c = float(np.hypot(*(pf - ps))) / 2
    b = math.sqrt(max(a * a - c * c, 0.0))
    u = (pf - ps) / max(2 * c, 1e-300)
    half = np.array([math.hypot(a * u[0], b * u[1]), math.hypot(a * u[1], b * u[0])])
    mid = (ps + pf) / 2
    return np.array([mid[0] - half[0], mid[0] + half[0], mid[1] - half[1], mid[1] + half[1]])


def shortest_free_path_zones(start: Sequence[float], target: Sequence[float], centres: Array, radii: Array,
                             zones: ZoneTable, first_bound: float = FIRST_BOUND) -> FreePath:
    """The shortest path from ``start`` to ``target`` that enters no circle (``centres``, ``radii``)
    and no zone of the table (each with its margin): exact, up to the arcs' sampled clearance
    (permissive). ``first_bound``: the first ellipse, as a multiple of the straight distance (a
    caller that knows a path about that long says so: the search costs grow with the ellipse)."""
    ps = np.asarray(start, dtype=float)
    pf = np.asarray(target, dtype=float)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    straight = float(np.hypot(*(pf - ps)))
    box = zones.box
    corners = np.column_stack([np.concatenate([[ps[0], pf[0]], centres[:, 0], zones.vx]),
                               np.concatenate([[ps[1], pf[1]], centres[:, 1], zones.vy])])
    tol = TOLERANCE * max(float(np.abs(corners).max()), 1.0)
    corner = zones.corner_discs()
    corner[:, 8] += len(radii)               # a zone's obstacle id follows the threats'
    discs = np.ascontiguousarray(np.vstack([
        np.column_stack([centres, radii, np.ones(len(radii)), np.zeros((len(radii), 4)), np.arange(len(radii))]),
        corner]))
    tc = np.ascontiguousarray(np.column_stack([centres, radii]).reshape(-1, 3))
    lo = np.vstack([corners, centres - radii[:, None], box[:, [0, 2]]]).min(axis=0)
    hi = np.vstack([corners, centres + radii[:, None], box[:, [1, 3]]]).max(axis=0)
    whole = np.array([lo[0], hi[0], lo[1], hi[1]])
    bounds = iter((*(straight * first_bound * f for f in FOLLOWING), math.inf))
    bound = straight * first_bound
    while True:
        ext = _ellipse_box(ps, pf, bound) if math.isfinite(bound) else whole
        length, chain, nx, ny, nd = zone_search.free_path_search(ps, pf, discs, tc, *zones.packed, bound, ext, tol)
        if math.isfinite(length):
            return FreePath(length=float(length), points=_sample(list(chain), nx, ny, nd, discs))
        if not math.isfinite(bound):
            return FreePath(length=math.inf, points=np.zeros((0, 2)))
        bound = next(bounds)


def _sample(chain: list[int], nx: Array, ny: Array, nd: Array, discs: Array) -> Array:
    """The path through ``chain``'s nodes: straight legs, and arcs sampled every ~2 degrees. The
    search walks round a disc node by node; a run of nodes on one disc is one arc (each step the
    short way: consecutive tangent points are less than a half turn apart)."""
    at = np.asarray(chain, dtype=np.int64)
    px, py, pd = nx[at].tolist(), ny[at].tolist(), nd[at].tolist()       # the chain's nodes, in order
    out = [np.array([[px[0], py[0]]])]
    q = 1
    while q < len(chain):
        d = pd[q - 1]
        if d >= 0 and pd[q] == d and discs[d, 2] > 0:
            c, r = discs[d, :2], float(discs[d, 2])
            cx, cy = float(c[0]), float(c[1])
            a0 = math.atan2(py[q - 1] - cy, px[q - 1] - cx)
            span, prev = 0.0, a0
            while q < len(chain) and pd[q] == d:
                ang = math.atan2(py[q] - cy, px[q] - cx)
                span += (ang - prev + math.pi) % (2 * math.pi) - math.pi
                prev = ang
                q += 1
            steps = max(2, int(abs(span) / ARC_STEP_RAD) + 1)
            th = a0 + np.linspace(0.0, span, steps)[1:]
            out.append(c + r * np.column_stack([np.cos(th), np.sin(th)]))
            continue
        out.append(np.array([[px[q], py[q]]]))
        q += 1
    return np.vstack(out)
