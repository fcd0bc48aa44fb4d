"""Where to search when other vehicles are in the way: the threat band widened round a giving-way arc.

efwa-pk's band follows the shortest threat-free path (:mod:`lavlink.plan.prior`). Another vehicle's
trajectory is not in that path's making: when a crossing vehicle will be where the band leads at the
same moment, every path in the band may come too close, and the way to give way (a detour that
crosses its route after it has passed, or ahead of it) lies far outside. A separated path differs
from the straight line by a smooth bulge to one side, early, midway or late, large enough to let
the other vehicle go by.

:func:`giving_way_arcs` lays out such bulges (both sides, peaks at a quarter, a half and three
quarters of the way, amplitudes up to half the leg) and the threat band's own best path is scored
with them. When the band already holds a separated path nothing changes; otherwise the space
becomes the hull of the band and the best separated arc ± two steps (the arc itself is a firework),
so EFWA refines the way round the traffic without losing the threat band. If no arc separates, the
naive box ``[-L/2, L/2]^n`` is searched with the least-short arc as a firework: the bridge then
reports the shortfall rather than a separation it does not have.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lavlink.plan.geometry import Array
from lavlink.plan.objective import PathObjective
from lavlink.plan.optimize import better
from lavlink.plan.prior import SearchSpace

PEAKS = (0.25, 0.5, 0.75)
AMPLITUDES = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)   # fractions of the leg
ARC_WIDTH_STEPS = 2.0


def giving_way_arcs(n: int, length: float) -> Array:
    """Smooth bulges off the straight line, (2 · len(PEAKS) · len(AMPLITUDES), n) ordinates."""
    x = np.arange(1, n + 1) / (n + 1)
    rows = []
    for peak in PEAKS:
        # a sine arc whose maximum sits at ``peak``: warp x so that peak maps to 1/2
        warp = np.log(0.5) / np.log(peak)
        shape = np.sin(np.pi * x**warp)
        for amplitude in AMPLITUDES:
            for side in (1.0, -1.0):
                rows.append(side * amplitude * length * shape)
    return np.asarray(rows)


def widen_for_traffic(objective: PathObjective, space: SearchSpace, seeds: Array) -> tuple[SearchSpace, Array, int]:
    """(space, seeds, evaluations spent): the band as it is when one of ``seeds`` keeps the
    separation, else widened round the best separated giving-way arc (see the module docstring)."""
    seeds = np.atleast_2d(seeds)
    cost, bad = objective.evaluate(seeds)
    work = len(seeds)
    if not bad.all():
        return space, seeds, work
    arcs = giving_way_arcs(objective.n, objective.frame.length)
    arc_cost, arc_bad = objective.evaluate(arcs)
    work += len(arcs)
    best = 0
    for i in range(1, len(arcs)):
        if better(float(arc_cost[i]), bool(arc_bad[i]), float(arc_cost[best]), bool(arc_bad[best])):
            best = i
    arc = arcs[best]
    step = objective.frame.length / (objective.n + 1)
    if arc_bad[best]:
        half = objective.frame.length / 2
        lo, hi = np.full(objective.n, -half), np.full(objective.n, half)
    else:
        lo = np.minimum(space.lo, arc - ARC_WIDTH_STEPS * step)
        hi = np.maximum(space.hi, arc + ARC_WIDTH_STEPS * step)
    widened = replace(space, lo=lo, hi=hi, centre=arc)
    return widened, np.vstack([arc, seeds]), work
