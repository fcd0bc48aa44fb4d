"""efwa-pk's search space in a world with zones (polygon no-fly zones, an operating area).

As among threats (docs/planner-decisions.md, D2), the space is a band of ±``band_steps`` ΔL round
a shortest free path — the exact one (the certificate's) and the one round zones grown by
:data:`lavlink.plan.zone_graph.ZONE_GROWTH_STEPS` of ΔL — ranked by their coarse in-band grid
optimum, feasibility first. What differs among zones (measured on the tuning worlds of
``configs/random-zones.toml``, docs/airspace.md):

- **The box's grid when the bands fail.** A free path may thread a passage no coded path fits
  through (coded waypoints sit at fixed abscissae, so a passage that bends within a step is
  closed to them): then neither band's grid holds a feasible path, or its best lies more than
  :data:`BOX_SUSPECT_PCT` above the certificate's bound. The paper's candidate spaces know nothing of zones, so instead one coarse
  feasible-first grid pass over the whole box (:data:`BOX_GRID` points per dimension, fewer if the
  bands' grids left less of the allowance) finds the homotopy class coded paths can use, and the
  band round its path is searched.
- **A local refinement of the seed.** Among many small zones EFWA's sparks seldom improve a coarse
  grid path that threads between them; :data:`REFINE_PASSES` feasible-first grid passes of
  :data:`REFINE_POINTS` points round the seed, each finer, polish it first (their work counts
  against the budget: ``points²`` path evaluations a pass).
- The paper's spaces and the certificate-suspect bands of less-grown circles are not tried: on the
  tuning worlds they changed no plan and cost two more searches round the zones.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from lavlink.plan.dp import band_seed, box_seed, refine_seed
from lavlink.plan.geometry import Array
from lavlink.plan.objective import PathObjective
from lavlink.plan.optimize import better
from lavlink.plan.prior import SearchSpace, ThreatInFrame, free_path_space
from lavlink.plan.visibility import FreePath

BOX_GRID = 41
MIN_BOX_GRID = 15
#: the box's grid is also tried when the bands' best lies this far (%) above the certificate's
#: bound (coded optima lie 0.1-0.5 % above it; the tuning worlds' worst 1.1 %)
BOX_SUSPECT_PCT = 3.0
#: the grown free path is searched for when the exact band's best lies this far (%) above the bound
GROWN_SUSPECT_PCT = 1.0
REFINE_PASSES = 3
REFINE_POINTS = 11
REFINE_FIRST_STEPS = 0.15        # the first refinement spans ± this many ΔL round the seed
REFINE_SHRINK = 0.3              # each later pass spans this fraction of the one before


def zone_space(objective: PathObjective, exact: FreePath | None, grown: Callable[[], FreePath | None],
               lower_bound: float, band_steps: float, seed_grid: int, budget: int | None,
               threats: list[ThreatInFrame]) -> tuple[SearchSpace, Array, int] | None:
    """The space, its seed fireworks and the work spent (in evaluations); None without any free
    path (the caller falls back on the paper's spaces, as for threats). ``grown()`` makes the
    grown free path (a search round the zones of its own): only when the exact band's grid holds
    no feasible path, or its best lies more than :data:`GROWN_SUSPECT_PCT` above the bound."""
    n, length = objective.n, objective.frame.length
    delta = length / (n + 1)
    allowance = math.inf if budget is None else budget / 2
    work = 0
    best: tuple[SearchSpace, Array, bool, float] | None = None
    bands: list[SearchSpace] = []

    def keep(space: SearchSpace, y: Array, feasible: bool) -> None:
        nonlocal best
        cost = float(objective(y[None, :])[0])
        if best is None or better(cost, not feasible, best[3], not best[2]):
            best = (space, y, feasible, cost)

    def consider(path: FreePath | None) -> None:
        nonlocal work
        if path is None or not path.exists:
            return
        along, cross = objective.frame.to_frame(path.points)
        space = free_path_space(along, cross, length, n, band_steps, threats)
        if space is None or any(np.array_equal(space.lo, b.lo) for b in bands):
            return
        bands.append(space)
        seeded = band_seed(objective, space.bounds, seed_grid, allowance - work, fallback=False)
        if seeded is None:
            keep(space, space.mid_seed, not bool(objective.evaluate(space.mid_seed[None, :])[1][0]))
            work += 1
            return
        y, feasible, spent = seeded
        work += spent + 1
        keep(space, y, feasible)

    def suspect(pct: float) -> bool:
        return best is None or not best[2] or (math.isfinite(lower_bound) and best[3] > lower_bound * (1 + pct / 100))

    consider(exact)
    if suspect(GROWN_SUSPECT_PCT):
        consider(grown())
    if suspect(BOX_SUSPECT_PCT):
        lo = np.full(n, -length / 2)
        # as fine a grid as the allowance leaves (the bands' grids may have spent much of it)
        grid = int(min(BOX_GRID, math.sqrt(max(allowance - work, 0.0))))
        boxed = box_seed(objective, np.column_stack([lo, -lo]), grid) if grid >= MIN_BOX_GRID else None
        if boxed is not None:
            y, feasible, spent = boxed
            work += spent + 1
            band = SearchSpace(lo=y - band_steps * delta, hi=y + band_steps * delta, sides=(), splits=(), rows=(),
                               centre=y)
            keep(band, y, feasible)
    if best is None:
        return None
    space, y, feasible, _ = best
    if feasible and REFINE_PASSES:
        y, spent = refine_seed(objective, space.bounds, y, REFINE_PASSES, REFINE_POINTS, REFINE_FIRST_STEPS * delta,
                               REFINE_SHRINK)
        work += spent
    return space, np.vstack([y, space.mid_seed]), work
