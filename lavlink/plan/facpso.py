"""FAC-PSO, the paper's baseline, as SPEC §5 reconstructs it (Zhang, Wu, Wang 2013).

Its equations could not be recovered; this is a reconstruction from its three named mechanisms, and
outputs label it so: logistic-map chaotic numbers in place of every uniform draw, rank-power fitness
scaling, and an inertia weight that adapts per particle to its scaled fitness. Like every lavlink
optimiser it ranks feasibility first (Deb's rule) for personal and global bests and the ranks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from lavlink.plan.geometry import Array
from lavlink.plan.optimize import (
    Objective,
    SearchResult,
    StopReason,
    as_bounds,
    best_index,
    evaluate,
    feasibility_ranked,
)
from lavlink.plan.optimize import better as better_than

LABEL = "FAC-PSO (reconstruction, SPEC §5)"
# The logistic map's fixed points and the preimages that fall onto them within a few steps.
_FORBIDDEN = np.array([0.0, 0.25, 0.5, 0.75, 1.0])


@dataclass(frozen=True)
class FACPSOOptions:
    particles: int = 20
    c1: float = 2.0
    c2: float = 2.0
    w_max: float = 0.9
    w_span: float = 0.5
    scaling_power: float = 4.0
    velocity_clamp_frac: float = 0.2
    max_evaluations: int = 10_000


class ChaoticStream:
    """Logistic-map numbers ``c <- 4 c (1 - c)`` in (0, 1), one independent orbit per array cell.

    Orbits are seeded from ``rng`` away from the map's fixed points; an orbit that floating point
    rounds onto one (the map is not invertible in floats) is reseeded.
    """

    def __init__(self, shape: tuple[int, ...], rng: np.random.Generator) -> None:
        self._rng = rng
        self._state = self._fresh(shape)

    def _fresh(self, shape: tuple[int, ...]) -> Array:
        c = self._rng.uniform(0.01, 0.99, size=shape)
        near = np.isclose(c[..., None], _FORBIDDEN, atol=1e-3).any(axis=-1)
        c[near] += 0.0123
        return c

    def next(self) -> Array:
        c = 4.0 * self._state * (1.0 - self._state)
        stuck = (c < 1e-9) | (c > 1 - 1e-9) | np.isclose(c[..., None], _FORBIDDEN, atol=1e-12).any(axis=-1)
        if stuck.any():
            c[stuck] = self._fresh(c.shape)[stuck]
        self._state = c
        return c.copy()


def rank_scaled_fitness(fitness: Array, power: float = 4.0) -> Array:
    """ŝ_i = (r_i / N)^power with the best particle ranked N (ties broken by index)."""
    n = fitness.size
    ranks = np.empty(n)
    ranks[np.argsort(-fitness, kind="stable")] = np.arange(1, n + 1)   # worst 1 ... best N
    return (ranks / n) ** power


def facpso(objective: Objective, bounds: ArrayLike, options: FACPSOOptions | None = None,
           rng: np.random.Generator | int | None = None, x0: ArrayLike | None = None) -> SearchResult:
    """Minimise ``objective`` over ``bounds`` with the FAC-PSO reconstruction."""
    opts = options or FACPSOOptions()
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    lo, hi = as_bounds(bounds)
    width = hi - lo
    vmax = opts.velocity_clamp_frac * width
    budget = opts.max_evaluations
    started = time.perf_counter()
    p = min(opts.particles, budget)
    chaos = ChaoticStream((3, p, lo.size), gen)

    x = lo + chaos.next()[0] * width
    if x0 is not None:
        seeds = np.clip(np.atleast_2d(np.asarray(x0, dtype=float)), lo, hi)[:p]
        x[: len(seeds)] = seeds
    v = (chaos.next()[0] * 2 - 1) * vmax
    f, bad = evaluate(objective, x)
    nfev = p
    pbest, pbest_f, pbest_bad = x.copy(), f.copy(), bad.copy()
    g = best_index(f, bad)
    gbest, gbest_f, gbest_bad = x[g].copy(), float(f[g]), bool(bad[g])
    history, history_nfev, history_seconds = [gbest_f], [nfev], [time.perf_counter() - started]
    history_bad = [gbest_bad]
    nit = 0
    while nfev < budget:
        # ranks in Deb's order: any feasible particle ranks above any infeasible one
        scaled = rank_scaled_fitness(feasibility_ranked(f, bad), opts.scaling_power)
        w = (opts.w_max - opts.w_span * scaled)[:, None]
        r = chaos.next()
        v = w * v + opts.c1 * r[0] * (pbest - x) + opts.c2 * r[1] * (gbest - x)
        v = np.clip(v, -vmax, vmax)
        x = x + v
        outside = (x < lo) | (x > hi)
        x = np.clip(x, lo, hi)
        v[outside] = 0.0
        take = min(p, budget - nfev)
        f_new, bad_new = evaluate(objective, x[:take])
        f = np.concatenate([f_new, f[take:]]) if take < p else f_new
        bad = np.concatenate([bad_new, bad[take:]]) if take < p else bad_new
        nfev += take
        nit += 1
        # Deb's rule: feasible beats infeasible; otherwise the lower objective
        better = np.where(bad[:take] == pbest_bad[:take], f[:take] < pbest_f[:take], ~bad[:take])
        pbest[:take][better], pbest_f[:take][better] = x[:take][better], f[:take][better]
        pbest_bad[:take][better] = bad[:take][better]
        g = best_index(pbest_f, pbest_bad)
        if better_than(float(pbest_f[g]), bool(pbest_bad[g]), gbest_f, gbest_bad):
            gbest, gbest_f, gbest_bad = pbest[g].copy(), float(pbest_f[g]), bool(pbest_bad[g])
        history.append(gbest_f)
        history_nfev.append(nfev)
        history_seconds.append(time.perf_counter() - started)
        history_bad.append(gbest_bad)
    return SearchResult(x=gbest, fun=gbest_f, nfev=nfev, nit=nit, history=np.array(history),
                          history_nfev=np.array(history_nfev), history_seconds=np.array(history_seconds),
                          reason=StopReason.EVALUATIONS, seconds=time.perf_counter() - started,
                          feasible=not gbest_bad, history_feasible=~np.array(history_bad))
