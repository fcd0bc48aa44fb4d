"""The Enhanced Fireworks Algorithm (Zheng, Janecek, Tan 2013) as SPEC §3 states it.

``efwa(objective, bounds, options, rng)`` minimises a vectorised objective over a box. Each of the
five EFWA operators is a function of its own so that it can be tested alone; one generation evaluates
all its sparks in a single objective call. The generation step draws its random numbers first
(:class:`Draws`) and then makes its sparks either in numpy (:func:`generation_sparks`, the oracle)
or in one compiled call (:func:`lavlink.plan.kernels.efwa_sparks`); both give the same sparks.
Fireworks are ranked feasibility first (SPEC §2.1).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lavlink.plan import kernels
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

EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class EFWAOptions:
    """EFWA parameters (SPEC §3 defaults) and the stopping budget."""

    fireworks: int = 5
    sparks: int = 50
    a: float = 0.04
    b: float = 0.8
    gaussian_sparks: int = 5
    amplitude_frac: float = 0.2
    amplitude_init_frac: float = 0.02
    amplitude_final_frac: float = 0.001
    max_evaluations: int = 10_000
    max_seconds: float | None = None
    stall_generations: int | None = None
    stall_tol: float = 0.0
    stall_rel_tol: float = 0.0   # an improvement below this fraction of the best cost is a stall
    backend: str = "numba"   # the generation step: compiled kernel, or "numpy" (the oracle)


def spark_counts(fitness: Array, m: int, a: float, b: float) -> NDArray[np.int_]:
    """Explosion sparks per firework: better fireworks get more, bounded to [round(a m), round(b m)]."""
    worst = fitness.max()
    s = m * (worst - fitness + EPS) / ((worst - fitness).sum() + EPS)
    # Clipping to [a m, b m] before rounding is the bounded rule: round(a m) below, round(b m) above.
    return np.rint(np.clip(s, a * m, b * m)).astype(int)


def amplitudes(fitness: Array, amplitude_max: Array) -> Array:
    """Explosion amplitude per firework and dimension: better fireworks search closer, (N, D)."""
    best = fitness.min()
    share = (fitness - best + EPS) / ((fitness - best).sum() + EPS)
    return share[:, None] * amplitude_max[None, :]


def minimal_amplitude(evaluations: int, budget: int, a_init: Array, a_final: Array) -> Array:
    """EFWA's non-linearly decreasing amplitude floor ``A_min(t)`` per dimension."""
    t = min(evaluations, budget)
    return a_init - (a_init - a_final) / budget * math.sqrt((2 * budget - t) * t)


def _random_dimension_masks(count: int, dims: int, rng: np.random.Generator) -> Array:
    """``count`` boolean rows, each choosing ``z = round(D U)`` (at least one) distinct dimensions."""
    z = np.maximum(1, np.rint(dims * rng.random(count))).astype(int)
    keys = rng.random((count, dims))
    # The z smallest keys of a row are a uniformly random z-subset of its dimensions.
    threshold = np.sort(keys, axis=1)[np.arange(count), z - 1]
    return keys <= threshold[:, None]


def explosion_sparks(fireworks: Array, counts: NDArray[np.int_], amps: Array, rng: np.random.Generator,
                     mask: Array | None = None) -> Array:
    """Sparks around each firework: an independent offset ``A_i,d U(-1, 1)`` on z random dimensions.

    ``mask`` (sparks, D) may bring the dimension choices, drawn with those of other sparks.
    """
    owner = np.repeat(np.arange(len(fireworks)), counts)
    dims = fireworks.shape[1]
    if mask is None:
        mask = _random_dimension_masks(len(owner), dims, rng)
    offsets = amps[owner] * rng.uniform(-1.0, 1.0, size=(len(owner), dims))
    return fireworks[owner] + offsets * mask


def gaussian_sparks(fireworks: Array, best: Array, count: int, rng: np.random.Generator,
                    mask: Array | None = None) -> Array:
    """``count`` sparks pulled towards (or past) the best: ``x_d + (best_d - x_d) e``, ``e ~ N(0, 1)``."""
    dims = fireworks.shape[1]
    base = fireworks[rng.integers(0, len(fireworks), size=count)]
    if mask is None:
        mask = _random_dimension_masks(count, dims, rng)
    e = rng.standard_normal(count)[:, None]
    return base + (best[None, :] - base) * e * mask


def _distinct(n: int, k: int, rng: np.random.Generator) -> Array:
    """``k`` distinct integers drawn uniformly from [0, n) (Floyd's algorithm: k draws, no shuffle)."""
    return _distinct_from(n, k, rng.random(max(k, 0)))


def _distinct_from(n: int, k: int, u: Array) -> Array:
    """Floyd's algorithm on ``k`` given uniforms in [0, 1)."""
    chosen: list[int] = []
    for i, j in enumerate(range(n - k, n)):
        v = min(int(u[i] * (j + 1)), j)
        chosen.append(j if v in chosen else v)
    return np.array(chosen, dtype=np.intp)


def select(candidates: Array, fitness: Array, keep: int, rng: np.random.Generator,
           infeasible: NDArray[np.bool_] | None = None) -> tuple[Array, Array]:
    """Elitism-random selection: the best candidate (Deb's rule), then ``keep - 1`` others drawn
    uniformly."""
    bad = np.zeros(len(fitness), dtype=bool) if infeasible is None else infeasible
    idx = _selection(fitness, bad, keep, rng.random(max(min(keep - 1, len(fitness) - 1), 0)))
    return candidates[idx], fitness[idx]


def _selection(fitness: Array, infeasible: NDArray[np.bool_], keep: int, u: Array) -> NDArray[np.intp]:
    best = best_index(fitness, infeasible)
    chosen = _distinct_from(len(fitness) - 1, min(keep - 1, len(fitness) - 1), u)
    chosen[chosen >= best] += 1           # draw among the others: skip over the best's index
    return np.concatenate([[best], chosen]).astype(np.intp)


@dataclass(frozen=True, eq=False)
class Draws:
    """Every random number one generation uses, drawn in two calls of the generator.

    Drawing them first makes the generation step a pure function of its inputs, so that the numpy
    implementation (the oracle) and the compiled one can be fed the same numbers and compared.
    """

    z: Array          # (S,)     how many dimensions each spark changes: round(D u), at least 1
    keys: Array       # (S, D)   the z smallest keys of a row pick its dimensions
    offsets: Array    # (Sx, D)  explosion offsets, as uniforms in [0, 1) (offset = A (2u - 1))
    base: Array       # (G,)     which firework each Gaussian spark starts from
    normals: Array    # (G,)     e ~ N(0, 1) of each Gaussian spark
    mapping: Array    # (S, D)   redraws for coordinates that leave the box
    selection: Array  # (N-1,)   Floyd's draws for the elitism-random selection

    @classmethod
    def draw(cls, rng: np.random.Generator, explosion: int, gaussian: int, dims: int,
             keep: int) -> Draws:
        total = explosion + gaussian
        u = rng.random(total * (1 + 2 * dims) + explosion * dims + gaussian + keep)
        # plain slicing: np.split costs more than the draw itself at these sizes
        a = total
        b = a + total * dims
        c = b + explosion * dims
        e = c + gaussian
        f = e + total * dims
        return cls(z=u[:a], keys=u[a:b].reshape(total, dims), offsets=u[b:c].reshape(explosion, dims),
                   base=u[c:e], normals=rng.standard_normal(gaussian),
                   mapping=u[e:f].reshape(total, dims), selection=u[f:])


def generation_sparks(fireworks: Array, counts: NDArray[np.int_], amps: Array, best: Array,
                      lo: Array, hi: Array, draws: Draws) -> Array:
    """One generation's explosion and Gaussian sparks, mapped into the box (numpy; the oracle).

    The same operators as :func:`explosion_sparks`, :func:`gaussian_sparks` and
    :func:`~lavlink.plan.optimize.map_to_bounds`, on pre-drawn numbers.
    """
    total, dims = draws.keys.shape
    z = np.maximum(1, np.rint(dims * draws.z)).astype(int)
    threshold = np.sort(draws.keys, axis=1)[np.arange(total), z - 1]
    mask = draws.keys <= threshold[:, None]
    owner = np.repeat(np.arange(len(fireworks)), counts)
    explosion = len(owner)
    sparks = fireworks[owner] + amps[owner] * (2.0 * draws.offsets - 1.0) * mask[:explosion]
    base = fireworks[np.minimum((draws.base * len(fireworks)).astype(int), len(fireworks) - 1)]
    gauss = base + (best[None, :] - base) * draws.normals[:, None] * mask[explosion:]
    new = np.vstack([sparks, gauss])
    out = (new < lo) | (new > hi)
    redraw = lo + draws.mapping * (hi - lo)
    new[out] = redraw[out]
    return new


def efwa(objective: Objective, bounds: ArrayLike, options: EFWAOptions | None = None,
         rng: np.random.Generator | int | None = None, x0: ArrayLike | None = None) -> SearchResult:
    """Minimise ``objective`` over ``bounds`` with EFWA, feasibility first.

    ``x0`` (k, D) are placed among the initial fireworks (the prior-knowledge mid-seed, or a warm start);
    the rest are drawn uniformly. Stops at the evaluation budget (never exceeded), the time budget, or
    after ``stall_generations`` without an improvement larger than ``stall_tol`` (absolute) or
    ``stall_rel_tol`` (relative to the best cost). Fireworks are ranked
    by Deb's rule (:mod:`lavlink.plan.optimize`): any feasible spark beats any infeasible one.
    """
    opts = options or EFWAOptions()
    if opts.backend not in ("numba", "numpy"):
        raise ValueError(f"unknown backend {opts.backend!r}")
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    lo, hi = as_bounds(bounds)
    dims = lo.size
    width = hi - lo
    a_hat = opts.amplitude_frac * width
    a_init, a_final = opts.amplitude_init_frac * width, opts.amplitude_final_frac * width
    budget = opts.max_evaluations
    started = time.perf_counter()

    fireworks = lo + gen.random((opts.fireworks, dims)) * width
    if x0 is not None:
        seeds = np.clip(np.atleast_2d(np.asarray(x0, dtype=float)), lo, hi)[: opts.fireworks]
        fireworks[: len(seeds)] = seeds
    fireworks = fireworks[: min(opts.fireworks, budget)]
    fit, bad = evaluate(objective, fireworks)
    nfev = len(fireworks)
    best_i = best_index(fit, bad)
    best_x, best_f, best_bad = fireworks[best_i].copy(), float(fit[best_i]), bool(bad[best_i])
    history, history_nfev, history_seconds = [best_f], [nfev], [time.perf_counter() - started]
    history_bad = [best_bad]
    nit, reason, stall = 0, StopReason.EVALUATIONS, 0
    compiled = opts.backend == "numba"

    while nfev < budget:
        if opts.max_seconds is not None and time.perf_counter() - started >= opts.max_seconds:
            reason = StopReason.TIME
            break
        a_min = minimal_amplitude(nfev, budget, a_init, a_final)
        if compiled:
            counts, amps = kernels.efwa_allocate(fit, bad, opts.sparks, opts.a, opts.b, a_hat, a_min)
        else:
            ranked = feasibility_ranked(fit, bad)
            counts = spark_counts(ranked, opts.sparks, opts.a, opts.b)
            amps = np.maximum(amplitudes(ranked, a_hat), a_min)
        explosion = int(counts.sum())
        keep = min(opts.fireworks, len(fireworks) + explosion + opts.gaussian_sparks) - 1
        draws = Draws.draw(gen, explosion, opts.gaussian_sparks, dims, max(keep, 0))
        if compiled:
            new = kernels.efwa_sparks(fireworks, counts, amps, best_x, lo, hi, draws.z, draws.keys,
                                      draws.offsets, draws.base, draws.normals, draws.mapping)
        else:
            new = generation_sparks(fireworks, counts, amps, best_x, lo, hi, draws)
        new = new[: budget - nfev]
        new_fit, new_bad = evaluate(objective, new)
        nfev += len(new)
        nit += 1
        pool_fit, pool_bad = np.concatenate([fit, new_fit]), np.concatenate([bad, new_bad])
        if compiled:
            idx = kernels.efwa_select(pool_fit, pool_bad, opts.fireworks, draws.selection)
        else:
            idx = _selection(pool_fit, pool_bad, opts.fireworks, draws.selection)
        fireworks = np.concatenate([fireworks, new])[idx]
        fit, bad = pool_fit[idx], pool_bad[idx]
        # Deb's rule for "improved": becoming feasible is an improvement of any size
        gained_feasibility = best_bad and not bool(bad[0])
        improved = np.inf if gained_feasibility else (best_f - float(fit[0]) if best_bad == bool(bad[0])
                                                      else -np.inf)
        if improved > 0:
            best_x, best_f, best_bad = fireworks[0].copy(), float(fit[0]), bool(bad[0])
        history.append(best_f)
        history_nfev.append(nfev)
        history_seconds.append(time.perf_counter() - started)
        history_bad.append(best_bad)
        stall = 0 if improved > max(opts.stall_tol, opts.stall_rel_tol * abs(best_f)) else stall + 1
        if opts.stall_generations is not None and stall >= opts.stall_generations:
            reason = StopReason.STALL
            break

    return SearchResult(x=best_x, fun=best_f, nfev=nfev, nit=nit, history=np.array(history),
                          history_nfev=np.array(history_nfev), history_seconds=np.array(history_seconds),
                          reason=reason, seconds=time.perf_counter() - started, feasible=not best_bad,
                          history_feasible=~np.array(history_bad))
