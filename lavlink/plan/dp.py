"""The exact reference solver: dynamic programming over a grid of ordinates (``method="dp"``).

The objective is a sum of per-segment terms, each a function of two consecutive ordinates, so its
minimum over a grid of ordinate values is a shortest path through a layered graph: O(n G² K) for G
grid values and K threats. A coarse grid over the whole box is solved first; each refinement lays a
finer grid in a band around the previous optimum; a bounded local search polishes the end result.
It is deterministic, and the yardstick for every "gap %" the benchmarks print.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from lavlink.plan.geometry import Array
from lavlink.plan.objective import PathObjective
from lavlink.plan.optimize import OptimizeResult, as_bounds


@dataclass(frozen=True)
class DPOptions:
    """Grid size, refinement passes, and how wide each refined band is in grid steps."""

    grid: int = 121
    refinements: int = 4
    band_steps: float = 3.0
    polish: bool = True


def grid_shortest_path(objective: PathObjective, grids: Array) -> tuple[Array, float]:
    """The cheapest path whose ordinate j is one of ``grids[j]`` (shape (n, G)): (ordinates, cost)."""
    n, g = grids.shape
    k = objective.k
    layers = [np.zeros(1), *grids, np.zeros(1)]      # start and target sit on the line
    value = np.zeros(1)
    back: list[np.ndarray] = []
    for i in range(n + 1):
        a, b = layers[i], layers[i + 1]
        ya = np.repeat(a, b.size)[:, None]
        yb = np.tile(b, a.size)[:, None]
        threat, length, _ = objective.segment_parts([i], ya, yb)
        cost = (k * threat[:, 0] + (1 - k) * length[:, 0]).reshape(a.size, b.size)
        total = value[:, None] + cost
        best = np.argmin(total, axis=0)
        back.append(best)
        value = total[best, np.arange(b.size)]
    # walk back from the target
    idx = np.zeros(n + 2, dtype=int)
    for i in range(n, -1, -1):
        idx[i] = back[i][idx[i + 1]]
    ordinates = np.array([grids[j, idx[j + 1]] for j in range(n)])
    return ordinates, float(value[0])


def dp(objective: PathObjective, bounds: Array, options: DPOptions | None = None) -> OptimizeResult:
    """Minimise ``objective`` over ``bounds`` by grid DP, refinement and a local polish."""
    opts = options or DPOptions()
    started = time.perf_counter()
    lo, hi = as_bounds(bounds)
    n = lo.size
    grids = np.linspace(lo, hi, opts.grid).T                  # (n, G)
    history: list[float] = []
    history_nfev: list[int] = []
    history_seconds: list[float] = []
    nfev = 0
    per_pass = opts.grid**2          # (n + 1) G² segments: G² paths' worth of evaluations
    best_y, best_f = grids[:, opts.grid // 2], np.inf
    for _ in range(opts.refinements + 1):
        y, f = grid_shortest_path(objective, grids)
        nfev += per_pass
        if f < best_f:
            best_y, best_f = y, f
        history.append(best_f)
        history_nfev.append(nfev)
        history_seconds.append(time.perf_counter() - started)
        step = (grids[:, -1] - grids[:, 0]) / (opts.grid - 1)
        half = opts.band_steps * step
        grids = np.linspace(np.maximum(best_y - half, lo), np.minimum(best_y + half, hi), opts.grid).T
    reason = "grid"
    if opts.polish:
        step = (grids[:, -1] - grids[:, 0]) / (opts.grid - 1)
        box = list(zip(np.maximum(best_y - 4 * step, lo), np.minimum(best_y + 4 * step, hi)))
        res = minimize(lambda v: float(objective(v[None, :])[0]), best_y, method="Powell", bounds=box,
                       options={"xtol": 1e-9, "ftol": 1e-12, "maxfev": 200 * n})
        nfev += int(res.nfev)
        if res.fun < best_f:
            best_y, best_f, reason = np.asarray(res.x, dtype=float), float(res.fun), "polished"
        history.append(best_f)
        history_nfev.append(nfev)
        history_seconds.append(time.perf_counter() - started)
    return OptimizeResult(x=best_y, fun=best_f, nfev=nfev, nit=opts.refinements + 1,
                          history=np.array(history), history_nfev=np.array(history_nfev),
                          history_seconds=np.array(history_seconds), reason=reason,
                          seconds=time.perf_counter() - started)
