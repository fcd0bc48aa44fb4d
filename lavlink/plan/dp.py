"""The exact reference solver: dynamic programming over grids of ordinates (``method="dp"``).

The objective is a sum of per-segment terms, each a function of two consecutive ordinates, so its
minimum over a grid of ordinate values is a shortest path through a layered graph: O(n G² K) for G
grid values and K threats, solved exactly by :func:`grid_dp`. Feasibility comes first (SPEC §2.1):
a feasible path's threat cost is 0, so the best feasible path is the shortest coded path that enters
no circle, and dp first solves the grid problem with every circle-entering segment forbidden; only
when no grid path is feasible does it minimise the full objective.

Why it is exact (up to ``tol``), and what the earlier dp missed:

- The first grid spans the whole box and also holds, at every abscissa a circle spans, ordinates
  just outside the circle's chord there (the optimum hugs circle edges, and a segment between two
  points on a circle cuts it), and points round the shortest threat-free paths (a narrow passage
  can be narrower than the uniform grid's step: on one held-out world the first version of this
  dp missed a path 8 % cheaper that way).
- Each refinement keeps *every* grid node that lies on a path within ``margin`` of the grid
  optimum (forward value + backward value, one pass each way), and lays the next, finer grid over
  the union of small intervals round those nodes. Two classes of paths (passing a threat on one
  side or the other) within the grid's error of each other are therefore both refined; the earlier
  dp refined round the single grid optimum and so once missed a feasible path 0.25 % better.
- The margin shrinks with the grid step; passes repeat until the step is below ``tol`` of the
  line's length. The grid optimum of each pass is kept in the next grid, so the cost never rises.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from lavlink.plan import kernels, zone_kernels
from lavlink.plan.geometry import Array
from lavlink.plan.objective import PathObjective
from lavlink.plan.optimize import SearchResult, StopReason, as_bounds


NO_EXTRA = np.zeros((0, 0, 0))
#: zone-edge ordinates a band's grid holds per dimension, the nearest to the band's middle
ZONE_EDGES_IN_BAND = 10     # grid_dp's zone layers in a world without zones (never read)


@dataclass(frozen=True)
class DPOptions:
    """Grid sizes, refinement and stopping rule (see the module docstring)."""

    grid: int = 121               # uniform points of the first grid over the box
    refine_grid: int = 41         # points of every refined grid
    band_steps: float = 3.0       # half-width, in steps of the previous grid, round each kept node
    margin: float = 0.2           # first pass keeps nodes within margin × (1 - k) × its step
    margin_decay: float = 0.25    # ... and each later pass a margin this much smaller
    tol: float = 1e-6             # stop when every dimension's step is below tol * L ...
    stall_tol: float = 1e-10      # ... or, once below stall_step * L, two passes in a row improved
    stall_step: float = 1e-4      #     the cost by less than stall_tol of it
    max_passes: int = 20
    edge_offsets: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0)   # in sagittas (see edge_ordinates)
    #: the first grid also holds this many points across ±1 ΔL round each shortest threat-free
    #: path (exact, and round circles grown by 1, 1/2, 1/4 of a step's sagitta): a passage too
    #: narrow for any uniform grid is found where the free path goes (0: off)
    free_path_points: int = 15
    free_path_growth: tuple[float | None, ...] = (None, 1.0, 0.5, 0.25)
    backend: str = "numba"        # or "numpy" (the oracle)


def grid_dp(objective: PathObjective, grids: Array, feasible_only: bool = False,
            backend: str = "numba") -> tuple[NDArray[np.int64], float, Array, Array]:
    """The cheapest path whose ordinate j is one of ``grids[j]`` ((n, G)), exactly.

    Returns (grid index of each ordinate, cost, forward values, backward values), where
    ``forward[j, g] + backward[j, g]`` is the cost of the best grid path through node (j, g). With
    ``feasible_only`` segments that enter a circle are forbidden (cost +inf everywhere if no grid
    path is feasible).
    """
    grids = np.ascontiguousarray(grids, dtype=float)
    if backend == "numba":
        t = objective.table
        extra, use_extra = NO_EXTRA, False
        if objective.zones is not None:
            extra = zone_kernels.zone_layers(grids, t.xs, *objective.zone_segments, *objective.zones.packed, t.k,
                                             feasible_only)
            use_extra = True
        idx, cost, fwd, bwd = kernels.grid_dp(grids, t.xs, t.ptr, t.thr, t.ca, t.cc, t.r2, t.deg, t.k,
                                              feasible_only, extra, use_extra)
        return idx, float(cost), fwd, bwd
    return _grid_dp_numpy(objective, grids, feasible_only)


def _layer(objective: PathObjective, i: int, a: Array, b: Array, feasible_only: bool) -> Array:
    ya = np.repeat(a, b.size)[:, None]
    yb = np.tile(b, a.size)[:, None]
    threat, length, gated = objective.segment_parts([i], ya, yb)
    k = objective.k
    if feasible_only:
        cost = np.where(gated[:, 0], np.inf, (1 - k) * length[:, 0])
    else:
        cost = k * threat[:, 0] + (1 - k) * length[:, 0]
    return cost.reshape(a.size, b.size)


def _grid_dp_numpy(objective: PathObjective, grids: Array, feasible_only: bool
                   ) -> tuple[NDArray[np.int64], float, Array, Array]:
    n, g = grids.shape
    zero = np.zeros(1)
    costs = [_layer(objective, 0, zero, grids[0], feasible_only)]
    costs += [_layer(objective, i, grids[i - 1], grids[i], feasible_only) for i in range(1, n)]
    costs.append(_layer(objective, n, grids[n - 1], zero, feasible_only))
    forward = np.empty((n, g))
    back = np.zeros((n, g), dtype=np.int64)
    forward[0] = costs[0][0]
    for i in range(1, n):
        total = forward[i - 1][:, None] + costs[i]
        back[i] = np.argmin(total, axis=0)
        forward[i] = total[back[i], np.arange(g)]
    backward = np.empty((n, g))
    backward[n - 1] = costs[n][:, 0]
    for i in range(n - 1, 0, -1):
        backward[i - 1] = (costs[i] + backward[i][None, :]).min(axis=1)
    final = forward[n - 1] + costs[n][:, 0]
    idx = np.empty(n, dtype=np.int64)
    idx[n - 1] = int(np.argmin(final))
    for i in range(n - 1, 0, -1):
        idx[i - 1] = back[i, idx[i]]
    return idx, float(final[idx[n - 1]]), forward, backward


def grid_shortest_path(objective: PathObjective, grids: Array, feasible_only: bool = False,
                       backend: str = "numba") -> tuple[Array, float]:
    """The cheapest grid path: (ordinates, cost)."""
    idx, cost, _, _ = grid_dp(objective, grids, feasible_only, backend)
    return np.asarray(grids)[np.arange(len(idx)), idx], cost


def edge_ordinates(objective: PathObjective, offsets: Array) -> list[Array]:
    """Per dimension, ordinates just outside each chord of a circle spanning its abscissa.

    ``offsets`` are in units of the sagitta ``ΔL² / (8 R)``: how far outside the circle two
    waypoints one step apart must be for the segment between them not to cut it. Both ends of
    every chord get every offset (plus a hair, 1e-6 L, so that offset 0 is outside the circle).
    """
    xs = objective.frame.abscissae(objective.n)
    delta = objective.frame.length / (objective.n + 1)
    dx = xs[:, None] - objective.centres_along[None, :]
    r = objective.radii[None, :]
    spans = np.abs(dx) < r
    half = np.sqrt(np.maximum(r**2 - dx**2, 0.0))
    sagitta = delta**2 / (8 * objective.radii)
    hair = 1e-6 * objective.frame.length
    cross = objective.centres_cross
    out = []
    for j in range(objective.n):
        s = np.nonzero(spans[j])[0]
        reach = half[j, s][:, None] + hair + sagitta[s][:, None] * offsets[None, :]
        out.append(np.concatenate([(cross[s][:, None] + reach).ravel(), (cross[s][:, None] - reach).ravel()]))
    return out


def free_path_centres(objective: PathObjective, growth: tuple[float | None, ...]) -> list[Array]:
    """The ordinates, at the coded abscissae, of the shortest threat-free paths round the circles
    (``None``) and round circles grown by ``g`` sagittas ``ΔL² / (8 R)`` (zones, if any, grown by
    ``g`` :data:`lavlink.plan.zone_graph.ZONE_GROWTH_STEPS` of ΔL); paths that turn back or do not
    exist are left out."""
    from lavlink.plan.visibility import shortest_free_paths   # noqa: PLC0415 (visibility imports kernels)

    length, n = objective.frame.length, objective.n
    delta = length / (n + 1)
    centres = np.column_stack([objective.centres_along, objective.centres_cross])
    xs = objective.frame.abscissae(n)
    radii = objective.radii
    sets = np.array([radii if g is None else radii + g * delta**2 / (8 * radii) for g in growth]
                    ).reshape(len(growth), -1)
    if objective.zones is None:
        paths = shortest_free_paths((0.0, 0.0), (length, 0.0), centres, sets)
    else:
        from lavlink.plan.zone_graph import ZONE_GROWTH_STEPS, shortest_free_path_zones   # noqa: PLC0415

        zones = objective.zones
        paths = [shortest_free_path_zones((0.0, 0.0), (length, 0.0), centres, radii_g,
                                          zones if g is None else zones.grown(g * ZONE_GROWTH_STEPS * delta))
                 for g, radii_g in zip(growth, sets)]
    out = []
    for path in paths:
        if path.exists and np.all(np.diff(path.points[:, 0]) >= -1e-9 * length):
            out.append(np.interp(xs, path.points[:, 0], path.points[:, 1]))
    return out


def zone_edge_ordinates(objective: PathObjective, hair: float) -> Array:
    """(n, E) ordinates where each coded abscissa's vertical line meets the zones' grown
    boundaries (offset edges and corner arcs), each ``hair`` to either side; NaN where a line
    misses. The optimum runs along straight offset edges with waypoints on them."""
    zones = objective.zones
    assert zones is not None
    xs = objective.frame.abscissae(objective.n)[:, None]
    poly = zones.kind != 2
    idx = np.concatenate([np.arange(a, b) for a, b, p in zip(zones.ptr[:-1], zones.ptr[1:], poly) if p] or
                         [np.zeros(0, dtype=np.int64)])
    owner = np.repeat(np.arange(zones.count), np.diff(zones.ptr))[idx]
    nxt = np.where(idx == zones.ptr[owner + 1] - 1, zones.ptr[owner], idx + 1)
    m = zones.margin[owner]
    ax, ay, bx, by = zones.vx[idx], zones.vy[idx], zones.vx[nxt], zones.vy[nxt]
    ex, ey = bx - ax, by - ay
    norm = np.hypot(ex, ey)
    ox, oy = ey / norm * m, -ex / norm * m          # the outward normal, as the table is oriented
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (xs - (ax + ox)) / ex                          # (n, E) along the offset edge
        on_edge = np.where((t >= 0) & (t <= 1) & (np.abs(ex) > 1e-12 * norm), ay + oy + t * ey, np.nan)
    reach = m[None, :] ** 2 - (xs - ax) ** 2
    root = np.sqrt(np.where(reach >= 0, reach, np.nan))
    values = np.concatenate([on_edge, ay + root, ay - root], axis=1)
    return np.concatenate([values + hair, values - hair], axis=1)


def edge_matrix(objective: PathObjective, offsets: Array, lo: Array, hi: Array) -> Array:
    """:func:`edge_ordinates` inside [lo, hi] as one (n, E) array, vectorised.

    Rows are padded with ``lo`` (a duplicate grid value changes no grid optimum).
    """
    xs = objective.frame.abscissae(objective.n)
    delta = objective.frame.length / (objective.n + 1)
    dx = xs[:, None] - objective.centres_along[None, :]                       # (n, K)
    r = objective.radii[None, :]
    half = np.sqrt(np.maximum(r**2 - dx**2, 0.0))
    reach = (half + 1e-6 * objective.frame.length)[:, :, None] + \
        (delta**2 / (8 * objective.radii))[None, :, None] * np.asarray(offsets)[None, None, :]
    cross = objective.centres_cross[None, :, None]
    values = np.concatenate([cross + reach, cross - reach], axis=2).reshape(objective.n, -1)
    spans = np.repeat(np.abs(dx) < r, 2 * len(offsets), axis=1)
    ok = spans & (values >= lo[:, None]) & (values <= hi[:, None])
    values = np.where(ok, values, np.inf)
    if objective.zones is not None:
        extra = objective.cached("zone_edges", lambda: zone_edge_ordinates(objective, 1e-6 * objective.frame.length))
        inside = np.isfinite(extra) & (extra >= lo[:, None]) & (extra <= hi[:, None])
        # among many zones only the edges nearest the band's middle (where the free path runs):
        # a grid pass costs the square of its points
        far = np.where(inside, np.abs(extra - ((lo + hi) / 2)[:, None]), np.inf)
        nearest = np.argpartition(far, ZONE_EDGES_IN_BAND - 1, axis=1)[:, :ZONE_EDGES_IN_BAND] \
            if far.shape[1] > ZONE_EDGES_IN_BAND else np.arange(far.shape[1])[None, :].repeat(far.shape[0], 0)
        rows = np.arange(extra.shape[0])[:, None]
        extra, inside = extra[rows, nearest], inside[rows, nearest]
        values = np.concatenate([values, np.where(inside, extra, np.inf)], axis=1)
        ok = np.concatenate([ok, inside], axis=1)
    values.sort(axis=1)
    width = int(ok.sum(axis=1).max()) if ok.size else 0
    values = values[:, :width]
    return np.where(np.isfinite(values), values, lo[:, None])


def _pack(columns: list[Array]) -> Array:
    """(n, G) grids from per-dimension value sets of different sizes (padded with repeats)."""
    g = max(len(c) for c in columns)
    out = np.empty((len(columns), g))
    for j, c in enumerate(columns):
        out[j] = np.concatenate([c, np.full(g - len(c), c[-1])])
    return out


def _refined_column(kept: Array, half: float, lo: float, hi: float, points: int, best: float
                    ) -> tuple[Array, float]:
    """``points`` values spread evenly over the union of [v - half, v + half] for v in ``kept``,
    inside [lo, hi], plus ``best`` itself; and their step."""
    kept = np.unique(kept)
    a = np.maximum(kept - half, lo)
    b = np.minimum(kept + half, hi)
    # merge overlapping intervals
    starts, ends = [a[0]], [b[0]]
    for s, e in zip(a[1:], b[1:]):
        if s <= ends[-1]:
            ends[-1] = max(ends[-1], e)
        else:
            starts.append(s)
            ends.append(e)
    widths = np.array(ends) - np.array(starts)
    total = widths.sum()
    if total <= 0:
        return np.array([best]), 0.0
    pos = np.linspace(0.0, total, points)
    cum = np.concatenate([[0.0], np.cumsum(widths)])
    which = np.clip(np.searchsorted(cum, pos, side="right") - 1, 0, len(widths) - 1)
    values = np.array(starts)[which] + (pos - cum[which])
    return np.unique(np.concatenate([values, [best]])), float(total / max(points - 1, 1))


def dp(objective: PathObjective, bounds: Array, options: DPOptions | None = None) -> SearchResult:
    """Minimise ``objective`` over ``bounds``, feasibility first, by refined grid DP."""
    opts = options or DPOptions()
    started = time.perf_counter()
    lo, hi = as_bounds(bounds)
    n = lo.size
    length = objective.frame.length
    columns = [np.linspace(lo[j], hi[j], opts.grid) for j in range(n)]
    step = (hi - lo) / max(opts.grid - 1, 1)
    if opts.edge_offsets:
        for j, extra in enumerate(edge_ordinates(objective, np.array(opts.edge_offsets))):
            extra = extra[(extra >= lo[j]) & (extra <= hi[j])]
            columns[j] = np.unique(np.concatenate([columns[j], extra]))
    if objective.zones is not None:
        edges = objective.cached("zone_edges", lambda: zone_edge_ordinates(objective, 1e-6 * length))
        for j, extra in enumerate(edges):
            extra = extra[np.isfinite(extra) & (extra >= lo[j]) & (extra <= hi[j])]
            columns[j] = np.unique(np.concatenate([columns[j], extra]))
    if opts.free_path_points:
        for centre in free_path_centres(objective, opts.free_path_growth):
            delta = length / (n + 1)
            band = np.linspace(centre - delta, centre + delta, opts.free_path_points, axis=1)
            for j in range(n):
                extra = band[j][(band[j] >= lo[j]) & (band[j] <= hi[j])]
                columns[j] = np.unique(np.concatenate([columns[j], extra]))
    grids = _pack(columns)
    feasible_only = True
    idx, best_f, fwd, bwd = grid_dp(objective, grids, True, opts.backend)
    if not np.isfinite(best_f):
        # no feasible grid path: minimise the objective itself (SPEC: lower objective wins)
        feasible_only = False
        idx, best_f, fwd, bwd = grid_dp(objective, grids, False, opts.backend)
    per_pass = grids.shape[1] ** 2
    nfev = per_pass
    best_y = grids[np.arange(n), idx]
    history, history_nfev, history_seconds = [best_f], [nfev], [time.perf_counter() - started]
    passes = 1
    stalled = 0
    margin = opts.margin * (1 - objective.k) * float(step.max())
    while passes < opts.max_passes and float(step.max()) > opts.tol * length and stalled < 2:
        through = fwd + bwd
        keep = through <= best_f + margin + 1e-12
        half = opts.band_steps * step
        if opts.backend == "numba":
            grids, step = kernels.refine_grids(grids, keep, best_y, half, lo, hi, opts.refine_grid)
        else:
            refined = [_refined_column(grids[j][keep[j]] if keep[j].any() else best_y[j:j + 1],
                                       half[j], lo[j], hi[j], opts.refine_grid, best_y[j])
                       for j in range(n)]
            step = np.array([st for _, st in refined])
            grids = _pack([c for c, _ in refined])
        idx, f, fwd, bwd = grid_dp(objective, grids, feasible_only, opts.backend)
        nfev += grids.shape[1] ** 2
        passes += 1
        # the grid's own error shrinks with its step: so does the margin of the kept nodes
        margin *= opts.margin_decay
        # a pass over a wide union of kept classes may not improve: only a fine grid may stall
        small = float(step.max()) <= opts.stall_step * length
        stalled = stalled + 1 if small and best_f - f <= opts.stall_tol * abs(best_f) else 0
        if f <= best_f:
            best_f, best_y = f, grids[np.arange(n), idx]
        history.append(best_f)
        history_nfev.append(nfev)
        history_seconds.append(time.perf_counter() - started)
    # the reported cost is the objective's own figure for the path (same numbers, summed as it sums)
    cost, infeasible = objective.evaluate(best_y[None, :])
    return SearchResult(x=best_y, fun=float(cost[0]), nfev=nfev, nit=passes,
                          history=np.array(history), history_nfev=np.array(history_nfev),
                          history_seconds=np.array(history_seconds),
                          reason=StopReason.GRID if feasible_only else StopReason.GRID_NO_FEASIBLE,
                          seconds=time.perf_counter() - started, feasible=not bool(infeasible[0]),
                          history_feasible=np.full(len(history), feasible_only))


def band_seed(objective: PathObjective, bounds: Array, grid: int = 15, max_work: float = np.inf,
              fallback: bool = True) -> tuple[Array, bool, int] | None:
    """The best feasible path on one coarse grid inside ``bounds`` (one pass, no refinement).

    efwa-pk's in-band check and seed: (ordinates, feasible, work in path evaluations). A band
    whose coarse grid holds no feasible path returns the objective's grid minimum instead (a second
    pass; with ``fallback=False`` the band's middle, unevaluated). The grid
    is ``grid`` even points per dimension (in a world with zones crowding towards the band's
    middle) plus the chord-edge and zone-edge ordinates inside the band. ``None``
    when the work (G² path evaluations' worth per pass, two passes without a feasible path)
    could exceed ``max_work``.
    """
    lo, hi = as_bounds(bounds)
    even = np.linspace(lo, hi, grid, axis=1)
    if objective.zones is not None:
        # among zones the passages are narrow and the free path (the band's middle) threads them:
        # the points crowd towards the middle (quadratically), as many as before
        u = np.linspace(-1.0, 1.0, grid)
        even = ((lo + hi) / 2)[:, None] + (np.sign(u) * u * u)[None, :] * ((hi - lo) / 2)[:, None]
    grids = np.concatenate([even, edge_matrix(objective, np.array(DPOptions().edge_offsets), lo, hi)], axis=1)
    per_pass = grids.shape[1] ** 2
    if per_pass > max_work:
        return None
    idx, cost, _, _ = grid_dp(objective, grids, True, objective.backend)
    feasible = bool(np.isfinite(cost))
    if not feasible:
        if not fallback:
            return (lo + hi) / 2, False, per_pass
        idx, cost, _, _ = grid_dp(objective, grids, False, objective.backend)
    return grids[np.arange(lo.size), idx], feasible, per_pass * (1 if feasible else 2)


def box_seed(objective: PathObjective, bounds: Array, grid: int, max_work: float = np.inf
             ) -> tuple[Array, bool, int] | None:
    """The best path on one uniform grid of ``grid`` points per dimension over ``bounds``
    (feasibility first; a second pass minimises the objective if no grid path is feasible): the
    box's homotopy classes, where the free-path bands fail. (ordinates, feasible, work), or
    ``None`` when the work (G² path evaluations a pass) could exceed ``max_work``."""
    lo, hi = as_bounds(bounds)
    if grid * grid > max_work:
        return None
    grids = np.linspace(lo, hi, grid, axis=1)
    idx, cost, _, _ = grid_dp(objective, grids, True, objective.backend)
    feasible = bool(np.isfinite(cost))
    if not feasible:
        if 2 * grid * grid > max_work:
            return (lo + hi) / 2, False, grid * grid
        idx, cost, _, _ = grid_dp(objective, grids, False, objective.backend)
    return grids[np.arange(lo.size), idx], feasible, grid * grid * (1 if feasible else 2)


def refine_seed(objective: PathObjective, bounds: Array, y: Array, passes: int, points: int, half: float,
                shrink: float) -> tuple[Array, int]:
    """``passes`` feasible-first grid passes round the feasible path ``y``: ``points`` values across
    ±``half`` of each ordinate (inside ``bounds``), plus the ordinate itself, ``half`` shrinking by
    ``shrink`` each pass; the path never gets worse (it is on every grid). (path, work)."""
    lo, hi = as_bounds(bounds)
    best = np.asarray(y, dtype=float).copy()
    best_cost = float(objective(best[None, :])[0])
    work = 0
    u = np.linspace(-1.0, 1.0, points)
    for _ in range(passes):
        grids = np.clip(best[:, None] + half * u[None, :], lo[:, None], hi[:, None])
        grids = np.concatenate([grids, best[:, None]], axis=1)
        idx, cost, _, _ = grid_dp(objective, grids, True, objective.backend)
        work += grids.shape[1] ** 2
        if np.isfinite(cost) and cost < best_cost:
            best, best_cost = grids[np.arange(lo.size), idx], cost
        half *= shrink
    return best, work
